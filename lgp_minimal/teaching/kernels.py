"""The Jupyter kernels that run chapters (``book``) and submissions (``grading``).

Both talk to their kernel over Unix sockets in a folder of their own (``transport="ipc"``) instead
of TCP ports on localhost: no port another process could reach, and no "Kernel is running over
TCP without encryption" warning on every kernel start. A kernel manager handed to ``nbclient``
is not shut down by it; :func:`shut_down` does that.
"""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path


def ipc_kernel_manager(folder: Path, prefix: Sequence[str] = ()):
    """An ``AsyncKernelManager`` for a python3 kernel whose sockets and connection file live in
    ``folder`` (keep its path short: a socket path has at most about 100 characters), its command
    started behind ``prefix`` (e.g. ``sandbox.kernel_prefix``)."""
    from jupyter_client import AsyncKernelManager

    class PrefixedKernelManager(AsyncKernelManager):
        def format_kernel_cmd(self, extra_arguments=None):
            return list(prefix) + super().format_kernel_cmd(extra_arguments)

    return PrefixedKernelManager(kernel_name="python3", transport="ipc", ip=str(Path(folder) / "kernel"),
                                 connection_file=str(Path(folder) / "kernel.json"))


def shut_down(km) -> None:
    """End ``km``'s kernel now if it still runs."""
    from jupyter_core.utils import run_sync

    try:
        if km.has_kernel:
            run_sync(km.shutdown_kernel)(now=True)
    except RuntimeError:
        pass
