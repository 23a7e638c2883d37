"""Stopping a command that runs notebooks (``book``, ``grade``) on Ctrl-C or SIGTERM.

While nbclient executes a notebook it answers both signals itself: it ends the kernel, and the
cell that was running fails. :func:`kernel_was_signalled` tells that from a cell that failed on its
own. When the run ends, nbclient puts back the default handlers, and the default for SIGTERM ends
the process at once. :func:`sigterm_as_interrupt` therefore makes SIGTERM raise KeyboardInterrupt
("SIGTERM"), and it puts its handler back each time the command calls ``rearm()`` (before each
notebook).
"""
from __future__ import annotations

import signal
from contextlib import contextmanager


def _interrupt(signum, frame):
    raise KeyboardInterrupt("SIGTERM")


@contextmanager
def sigterm_as_interrupt():
    """Within the block SIGTERM raises KeyboardInterrupt("SIGTERM"); yields ``rearm``, to call
    after each notebook run. The previous handler comes back on leaving."""
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        yield lambda: signal.signal(signal.SIGTERM, _interrupt)
    finally:
        signal.signal(signal.SIGTERM, previous)


def kernel_was_signalled(client) -> bool:
    """Whether nbclient ended ``client``'s kernel because of Ctrl-C or SIGTERM during its run."""
    return hasattr(client, "_async_cleanup_kernel_future")
