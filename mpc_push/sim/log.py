"""The log of a closed-loop run: one row per control step, SI units.

The loop does not hold the run in memory: it fills a buffer of
:data:`CHUNK_STEPS` rows and :class:`LogFile` writes each full buffer to an
unnamed temporary file (``tempfile.TemporaryFile``: no name on disk, so
nothing is left behind even after ``kill -9``), one contiguous block per
column.  The finished :class:`RunLog`'s columns are read-only memory maps of
that file: the operating system pages them in when metrics, figures or the
CSV writer read them, and may drop them again, so the loop's resident memory
does not grow with the run's duration.  The file is removed when the last
column is released.
"""

from __future__ import annotations

import errno
import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import BinaryIO

import numpy as np
from numpy.typing import NDArray

#: Columns of ``trajectory.csv``, in order.  Units: s, m, m/s, m/s^2, N, N/s.
#: ``tau1``/``tau2`` are the controller's actuator forces (its integrator),
#: ``tau1_applied``/``tau2_applied`` what the plant's actuators exert (after
#: saturation), ``f_ext`` the mean external force on the object over the
#: period that starts at ``t``; ``x_meas``/``v_meas`` what the controller was
#: handed at ``t`` (delayed, if the sensors are); ``pull_demand`` the pull
#: the controller's model predicts for the applied command,
#: ``pull_demand_unprojected`` for its command before a first-move projection
#: (the MPC's; equal to ``pull_demand`` without one).  A controller with an
#: estimator adds, after these, the estimate it acted on at ``t``:
#: ``mpc_push.estimation.estimator.ESTIMATE_COLUMNS`` (``est_x_o``, ...,
#: ``est_mo``, ``est_alarm``, ...; booleans and counts as floats); a log without
#: them is of a controller that acted on the raw measurement.
COLUMNS: tuple[str, ...] = (
    "t",
    "x_d",
    "v_d",
    "a_d",
    "x_o",
    "v_o",
    "a_o",
    "x_meas",
    "v_meas",
    "F1",
    "F2",
    "F_I",
    "F_I_d",
    "F1_d",
    "tau1",
    "tau2",
    "u1",
    "u2",
    "x1",
    "x2",
    "gap1",
    "gap2",
    "pull_demand",
    "pull_demand_unprojected",
    "separated_time",
    "max_gap_step",
    "min_F1_step",
    "max_F2_step",
    "impacts",
    "f_ext",
    "tau1_applied",
    "tau2_applied",
    "z_o",
)


@dataclass
class RunLog:
    """A logged closed-loop run: one row per control step.

    From :func:`~mpc_push.sim.simulate` the columns are read-only memory maps
    (:class:`LogFile`); copy one (``np.array(column)``) to change it.
    """

    columns: dict[str, NDArray[np.float64]]
    dt: float
    controller_metrics: dict[str, float] = field(default_factory=dict)
    #: s, wall clock of the closed loop, set by ``simulate``: the metric ``wall_time``
    #: (its one definition: ``mpc_push/metrics/registry.py``).
    wall_time: float = 0.0
    failure: str | None = None  # set when the run ended early (non-finite value, ...)
    drop_time: float | None = None  # s, when the plant reported the object dropped (run ends)

    def __len__(self) -> int:
        return len(self.columns["t"])

    @property
    def has_estimate(self) -> bool:
        """Whether the controller acted through an estimator (the ``est_*`` columns are logged)."""
        return "est_mo" in self.columns

    def as_matrix(self) -> NDArray[np.float64]:
        """The :data:`COLUMNS` as a matrix, one row per step (the ``est_*`` columns left out)."""
        return np.column_stack([self.columns[c] for c in COLUMNS])


#: Rows the closed loop buffers before writing them to its :class:`LogFile`.
CHUNK_STEPS = 4096


class LogFile:
    """Columns of ``steps`` float64 rows, written a chunk at a time, read back as memory maps.

    The file holds one contiguous block of ``steps`` values per column
    (column ``i`` at byte ``8 i steps``); it is sparse until written, so a run
    that ends early costs only the rows it logged.  A system error (a full or
    read-only ``TMPDIR``) is an ``OSError`` whose ``filename`` names the
    temporary folder.
    """

    def __init__(self, names: Sequence[str], steps: int) -> None:
        self.names = tuple(names)
        self.steps = int(steps)
        self._file = open_temp_log()
        try:
            os.ftruncate(self._file.fileno(), max(1, len(self.names) * self.steps) * 8)
        except OSError as exc:
            self._file.close()
            raise _located(exc) from None

    def write(self, start: int, block: NDArray[np.float64]) -> None:
        """Write ``block`` (one row per column, C-contiguous rows) as steps ``start ..``."""
        fd = self._file.fileno()
        for i, row in enumerate(block):
            data = np.ascontiguousarray(row, dtype=np.float64).data.cast("B")
            offset = (i * self.steps + start) * 8
            while data:
                try:
                    done = os.pwrite(fd, data, offset)
                except OSError as exc:
                    raise _located(exc) from None
                data, offset = data[done:], offset + done

    def columns(self, rows: int) -> dict[str, NDArray[np.float64]]:
        """The first ``rows`` steps of every column, read-only, and close the file."""
        try:
            if rows == 0 or not self.names:
                return {name: np.empty(0) for name in self.names}
            mm = np.memmap(self._file, dtype=np.float64, mode="r", shape=(len(self.names), self.steps))
            return {name: mm[i, :rows] for i, name in enumerate(self.names)}
        finally:
            self._file.close()  # the map keeps the (unnamed) file until the columns are released

    def close(self) -> None:
        self._file.close()


def temp_folder() -> str:
    """The folder of the run's temporary log: ``TMPDIR`` when it is set, else the system's.

    Python's :func:`tempfile.gettempdir` passes over a ``TMPDIR`` that is missing or
    unwritable and silently uses another folder; a user who set ``TMPDIR`` (a
    fast disk, a quota) is told instead: an ``OSError`` naming ``TMPDIR`` and why.
    """
    chosen = os.environ.get("TMPDIR")
    if not chosen:
        return tempfile.gettempdir()
    where = f"TMPDIR={chosen} (the run's temporary log)"
    if not os.path.isdir(chosen):
        code = errno.ENOENT if not os.path.lexists(chosen) else errno.ENOTDIR
        raise OSError(code, os.strerror(code), where)
    if not os.access(chosen, os.W_OK | os.X_OK):
        raise OSError(errno.EACCES, os.strerror(errno.EACCES), where)
    return chosen


def _where() -> str:
    """The temporary folder as a message names it: ``TMPDIR=...`` when the user set it."""
    chosen = os.environ.get("TMPDIR")
    return f"TMPDIR={chosen}" if chosen else tempfile.gettempdir()


def _located(exc: OSError) -> OSError:
    """``exc`` naming the temporary folder the log is written to."""
    return OSError(exc.errno, exc.strerror, f"{_where()} (the run's temporary log)")


def open_temp_log() -> BinaryIO:
    """An unnamed temporary file in :func:`temp_folder`; an ``OSError`` names the folder.

    Also the commands' check before any work: a log that cannot be made is
    one line naming the folder, exit 1, before anything runs.
    """
    folder = temp_folder()
    try:
        return tempfile.TemporaryFile(prefix="mpc-push-log-", dir=folder)
    except OSError as exc:
        raise _located(exc) from None
