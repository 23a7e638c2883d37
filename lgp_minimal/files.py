"""Files that readers can trust: written atomically, identified by their sha256.

Caches, checkpoints and the store of trained models are written through :func:`atomic_write`, so an
interrupted write never leaves half a file that a later run would read, and two processes filling
the same entry (a book build beside the tests) never share a temporary file. A long run calls
:func:`ensure_writable` before its work, so a read-only folder fails at once instead of after an
hour of training; folders named by environment variables go through :func:`env_path`.
:func:`exclusive` lets one process at a time produce an entry that several may ask for at once
(two notebooks, or two test workers, that need the same model).
"""
from __future__ import annotations

import hashlib
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path

try:
    import fcntl
except ImportError:                          # Windows: no advisory locks; entries are still atomic
    fcntl = None


_UMASK = os.umask(0o022)                     # read once (os.umask can only be read by setting it)
os.umask(_UMASK)


def atomic_write(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to a temporary file of its own beside ``path``, then rename it over ``path``:
    readers see the old file or the new one, never half of one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())              # on disk before the rename makes it visible
        os.chmod(tmp, 0o666 & ~_UMASK)        # as open() would create it (mkstemp makes 0600)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def file_sha256(path: str | Path) -> str:
    """The sha256 of a file's bytes, as 64 hex digits."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


class NotWritableError(PermissionError):
    """A folder that a run must write to cannot be written."""


def env_path(var: str) -> Path | None:
    """The path in environment variable ``var`` with ``~`` and ``$VARS`` expanded, or None if
    it is unset or empty (``LGP_CACHE='~/lgpcache'`` is the reader's home, not a folder named ~)."""
    value = os.environ.get(var, "").strip()
    if not value:
        return None
    expanded = os.path.expanduser(os.path.expandvars(value))
    if "$" in expanded:
        raise ValueError(f"${var}={value!r} names an environment variable that is not set; "
                         "set it or write the path out")
    return Path(expanded)


def ensure_writable(folder: str | Path, what: str, fix: str) -> Path:
    """Create ``folder`` if needed and check that a file can be written in it, else raise
    NotWritableError naming the folder, ``what`` was to be written there, and ``fix``."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".lgp-write-test.", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise NotWritableError(f"cannot write {what} in {folder} ({err.strerror or err}); "
                               f"{fix}") from err
    return folder


@contextmanager
def exclusive(lock_path: str | Path):
    """Hold an advisory lock on ``lock_path`` (created if missing) for the ``with`` block: a second
    process entering the block for the same path waits until the first leaves it, then finds what
    the first wrote. Where locks are not available (no ``fcntl``, or a folder that cannot be
    written) the block runs unlocked: atomic writes still keep every file whole."""
    handle = None
    if fcntl is not None:
        try:
            Path(lock_path).parent.mkdir(parents=True, exist_ok=True)
            handle = open(lock_path, "a")
            fcntl.flock(handle, fcntl.LOCK_EX)
        except OSError:
            if handle is not None:
                handle.close()
            handle = None
    try:
        yield
    finally:
        if handle is not None:
            fcntl.flock(handle, fcntl.LOCK_UN)
            handle.close()
