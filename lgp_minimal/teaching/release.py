"""The student release: the repository as students get it, without the instructor's ``solutions/``.

``python -m lgp_minimal release [OUT.zip]`` (or ``make release``) writes a zip of every file git
tracks, as it is in the working tree, under one folder ``lgp/``, leaving out ``solutions/``. It
refuses to start while an exercise is out of date with its solution (the release would hand out an
old blank) and checks what it wrote: no notebook in it holds a solution region or an
instructor-only check. It never writes over an existing file. In the release, ``make test`` runs
the chapters and the exercises' checks and skips the tests that need the solutions.
"""
from __future__ import annotations

import json
import os
import subprocess
import tempfile
import zipfile
from pathlib import Path

from .exercise_generation import BEGIN, HIDDEN_TAG, exercise_status

INSTRUCTOR_ONLY = ("solutions/",)     # what a release leaves out
FOLDER = "lgp"                        # the folder the release unpacks into


def tracked_files(root: Path) -> list[str]:
    """The files git tracks in ``root`` (relative, '/'-separated), without the instructor's."""
    try:
        listed = subprocess.run(["git", "-C", str(root), "ls-files", "-z"], capture_output=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        raise ValueError(f"{root} is not a git checkout (or git is missing): the release is made from the "
                         "files git tracks, so run it in the repository the kit came in") from None
    names = [n for n in listed.decode().split("\0") if n]
    return [n for n in names if not n.startswith(INSTRUCTOR_ONLY)]


def instructor_content(name: str, data: bytes) -> str | None:
    """Why a released file must not go to students (a solution region or an instructor-only check
    in a notebook), or None."""
    if not name.endswith(".ipynb"):
        return None
    try:
        cells = json.loads(data).get("cells", [])
    except ValueError:
        return None
    for k, cell in enumerate(cells):
        source = cell.get("source", "")
        source = "".join(source) if isinstance(source, list) else source
        if BEGIN in source:
            return f"cell {k} holds a solution region ({BEGIN})"
        if HIDDEN_TAG in cell.get("metadata", {}).get("tags", []):
            return f"cell {k} is an instructor-only check (tagged {HIDDEN_TAG!r})"
    return None


def make_release(out: Path, root: Path, report=print) -> Path:
    """Write the student release of ``root`` to ``out`` (a new zip file); returns ``out``."""
    out, root = Path(out), Path(root)
    if out.exists():
        raise ValueError(f"{out} exists and is left as it is; give another file name or move it away")
    stale = {p.name: s for p, s in exercise_status(root / "solutions", root / "exercises").items() if s != "up to date"}
    if stale:
        raise ValueError("exercises/ does not match solutions/ (" + "; ".join(f"{n}: {s}" for n, s in stale.items())
                         + "): run `python -m lgp_minimal exercises` (and commit) before releasing")
    names = tracked_files(root)
    problems = []
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, partial = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".partial", dir=out.parent)
    os.close(fd)
    partial, skipped = Path(partial), 0
    with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as zf:
        for name in names:
            path = root / name
            if not path.is_file():                   # deleted in the working tree
                skipped += 1
                continue
            data = path.read_bytes()
            why = instructor_content(name, data)
            if why:
                problems.append(f"{name}: {why}")
            info = zipfile.ZipInfo(f"{FOLDER}/{name}", date_time=(2019, 1, 1, 0, 0, 0))
            info.external_attr = (os.stat(path).st_mode & 0o777 | 0o100000) << 16
            info.compress_type = zipfile.ZIP_DEFLATED
            zf.writestr(info, data)
    if problems:
        partial.unlink()
        raise ValueError("the release would hand out what is the instructor's:\n  " + "\n  ".join(problems))
    if out.exists():
        partial.unlink()
        raise ValueError(f"{out} appeared while the release was written; it is left as it is")
    partial.rename(out)
    report(f"release: {len(names) - skipped} files (without {', '.join(INSTRUCTOR_ONLY)}) in {out}"
           + (f"; {skipped} tracked files missing from the working tree were left out" if skipped else ""))
    return out
