"""Running a student's notebook kernel apart from everything else of the instructor's.

``python -m lgp_minimal grade`` starts each submission's kernel through :func:`kernel_prefix`:

- with **user namespaces** (Linux, ``unshare`` from util-linux; no root needed), the kernel runs
  in its own mount, PID and network namespaces: the whole filesystem is read-only except the
  submission's own temporary folder, the folders in ``hide`` (the other submissions, the
  solutions, the grades) are empty, there is no network, and when the kernel ends every process it
  started ends with it (``--kill-child``: the namespace's first process takes the others along);
- without them, the kernel still runs in its own process group (killed as a group afterwards),
  with its working directory, ``$HOME`` and caches in the temporary folder; files elsewhere are
  then only protected by their permissions, which the grader says in its output.

:func:`isolation` says which of the two this machine gives.
"""
from __future__ import annotations

import functools
import shlex
import shutil
import subprocess
from pathlib import Path

NAMESPACES = "user namespaces (read-only filesystem, no network, hidden submissions)"
PROCESS_GROUP = "process group only (no user namespaces here: other files are protected only by their permissions)"


@functools.lru_cache(maxsize=1)
def isolation() -> str:
    """:data:`NAMESPACES` where ``unshare`` can make them for this user, else :data:`PROCESS_GROUP`."""
    unshare = shutil.which("unshare")
    if unshare is None:
        return PROCESS_GROUP
    try:
        probe = subprocess.run([unshare, "-Urmpnf", "--kill-child", "sh", "-c",
                                "mount -o remount,bind,ro / && mount -t tmpfs none /tmp"],
                               capture_output=True, timeout=20)
    except (OSError, subprocess.TimeoutExpired):
        return PROCESS_GROUP
    return NAMESPACES if probe.returncode == 0 else PROCESS_GROUP


def kernel_prefix(writable: Path, hide: list[Path]) -> list[str]:
    """The command that the kernel's own command line follows: an empty list without namespaces,
    else ``unshare`` with a shell that first hides ``hide`` (an empty tmpfs over each existing
    folder), makes every mount read-only except ``writable`` and a private ``/dev/shm``, and then
    runs the kernel and waits for it."""
    if isolation() != NAMESPACES:
        return []
    q = lambda p: shlex.quote(str(Path(p).resolve()))
    keep = {str(Path(writable).resolve()), *(str(Path(h).resolve()) for h in hide)}
    steps = ["set -e", f"mount --bind {q(writable)} {q(writable)}"]      # its own mount: stays writable
    steps += [f"mount -t tmpfs -o ro,size=4k none {q(h)}" for h in hide if Path(h).is_dir()]
    steps += ["mount -t tmpfs -o size=64m none /dev/shm", "mount -o remount,bind,ro /"]
    for line in Path("/proc/self/mounts").read_text().splitlines():   # other file systems: read-only too
        target = line.split()[1].replace("\\040", " ")
        if target != "/" and target not in keep and not target.startswith(("/proc", "/sys", "/dev")):
            steps.append(f"mount -o remount,bind,ro {shlex.quote(target)} 2>/dev/null || true")
    # the kernel runs as the namespace's second process, in the foreground of the first: the first
    # ignores the signals it has no handler for, a background job ignores SIGINT, and the grader
    # interrupts a cell that runs too long with SIGINT. JPY_PARENT_PID=1 keeps the kernel from
    # taking its parent's PID 1 as the sign that the grader has gone; the grader going ends the
    # namespace instead (setpriv --pdeathsig kills unshare, which kills the rest).
    script = "\n".join(steps) + '\nexport JPY_PARENT_PID=1\n"$@"'
    unshare = [shutil.which("unshare") or "unshare", "-Urmpnf", "--kill-child", "sh", "-c", script, "lgp-sandbox"]
    setpriv = shutil.which("setpriv")
    return ([setpriv, "--pdeathsig", "KILL"] if setpriv else []) + unshare
