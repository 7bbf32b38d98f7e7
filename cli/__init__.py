"""The ``mpc-push`` command line (installed as the package ``mpc_push_cli``).

Importing the command pulls in numpy, pydantic and the rest, a fraction of a
second in which Ctrl-C or SIGTERM would print an import traceback.  Until the
command's own handlers take over (``cli/common.py``), they and SIGHUP end the
process at once with the shell's codes (130, 143, 129) and one line: nothing has been written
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
# imports the package, a test runner or a worker that ignores SIGINT, keeps its handlers. A
# spawn-started worker imports the command's main module with the command's sys.argv; it is told
# apart by its own command line (``--multiprocessing-fork``) and keeps the default handlers.
if os.path.basename(sys.argv[0] if sys.argv else "") in ("mpc-push", "__main__.py") and (
    "--multiprocessing-fork" not in getattr(sys, "orig_argv", ())
):
    # One BLAS thread, as in the sweep workers (mpc_push/experiments/executors.py), unless the
    # user set otherwise: every matrix here is small (at most a few hundred rows), so threads only
    # add their synchronisation, which on a busy machine costs milliseconds per call (measured: a
    # run of the DAQP adaptive MPC in mass_error_adaptive.yaml 2.2 s with OpenBLAS threads, 0.74 s
    # without, load ~2.5 on 2 cores). Set before numpy is imported by the console script; under
    # ``python -m mpc_push`` the package (and numpy) is imported first, so there it takes effect only
    # in the processes the command starts (sweep workers set it themselves).
    for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(_name, "1")
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, _early_exit)
    if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
        signal.signal(signal.SIGTERM, _early_exit)
    if signal.getsignal(signal.SIGHUP) is signal.SIG_DFL:  # under nohup it stays ignored
        signal.signal(signal.SIGHUP, _early_exit)
