"""Progress bars: a live widget in Jupyter, a text line in the built book's pages.

Every long loop of the library shows a ``tqdm`` bar. In a live notebook ``tqdm.auto`` draws it as a
widget; in a page of the built book a widget is only its saved state, a bar frozen where it
started. So the book build sets ``LGP_PROGRESS=text``: the bars are then written as text, and the
build keeps each bar's last line (``book.clean_progress_text``), what it showed when it finished.
The variable is read for each bar, so setting it in a running kernel takes effect at the next one.
"""
from __future__ import annotations

import os

from .paths import PROGRESS_ENV_VAR


def tqdm(*args, **kwargs):
    """A ``tqdm`` bar: text when ``$LGP_PROGRESS`` is "text", else ``tqdm.auto``'s (a widget in
    Jupyter, text elsewhere). Takes what ``tqdm.tqdm`` takes."""
    if os.environ.get(PROGRESS_ENV_VAR, "").lower() == "text":
        from tqdm.std import tqdm as bar
    else:
        from tqdm.auto import tqdm as bar
    return bar(*args, **kwargs)


__all__ = ["PROGRESS_ENV_VAR", "tqdm"]
