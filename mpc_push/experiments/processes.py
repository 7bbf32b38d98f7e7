"""Child processes that never outlive the command that started them.

Every worker this package starts (the figure renderer of ``compare``, the
local sweep pool) runs :func:`worker_initializer` first:

* on Linux it asks the kernel for ``SIGKILL`` when its parent dies
  (``prctl(PR_SET_PDEATHSIG)``), so even a ``kill -9`` of the command takes its
  workers with it and nothing keeps holding the caller's stdout/stderr; a
  parent that died before the call is detected by comparing the parent pid;
* it ignores ``SIGINT``: Ctrl-C in a terminal reaches the whole process group,
  and only the parent should react (one message, no traceback from a worker);
  the parent then shuts its pools down.

Elsewhere (no ``prctl``) the second point still holds and the first degrades
to what the platform's process pools do on their own.
"""

from __future__ import annotations

import os
import signal
import sys

_PR_SET_PDEATHSIG = 1  # linux/prctl.h


def die_with_parent(expected_parent: int | None = None) -> bool:
    """Have the kernel kill this process when its parent exits (Linux); ``True`` if armed.

    ``expected_parent`` is the pid the parent had when it started us: if the
    parent is already gone (we were re-parented), exit at once.
    """
    if not sys.platform.startswith("linux"):
        return False
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        armed = libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0
    except (OSError, AttributeError):  # pragma: no cover - exotic libc
        return False
    if expected_parent is not None and os.getppid() != expected_parent:
        os._exit(1)  # the parent died before the signal was armed
    return armed


def worker_initializer(parent_pid: int) -> None:
    """``initializer`` for process pools: die with the parent, leave Ctrl-C to the parent."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent(parent_pid)
