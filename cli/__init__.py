"""The ``mpc-push`` command line (installed as the package ``mpc_push_cli``).

Importing the command pulls in numpy, pydantic and the rest, a fraction of a
second in which Ctrl-C or SIGTERM would print an import traceback.  Until the
command's own handlers take over (``cli/common.py``), both end the process at
once with the shell's codes (130, 143) and one line: nothing has been written
yet, so there is nothing to keep.
"""

import os
import signal
import sys


def _early_exit(signum: int, _frame: object) -> None:
    os.write(2, b"Interrupted before the command started: nothing was written.\n")
    sys.stderr.flush()
    os._exit(128 + signum)


# Only as the command itself (the console script, ``python -m mpc_push``): a program that
# imports the package, a test runner or a worker that ignores SIGINT, keeps its handlers.
if os.path.basename(sys.argv[0] if sys.argv else "") in ("mpc-push", "__main__.py"):
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, _early_exit)
    if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
        signal.signal(signal.SIGTERM, _early_exit)
