"""The log of a closed-loop run: one row per control step, SI units."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

#: Columns of ``trajectory.csv``, in order.  Units: s, m, m/s, m/s^2, N, N/s.
#: ``tau1``/``tau2`` are the controller's actuator forces (its integrator),
#: ``tau1_applied``/``tau2_applied`` what the plant's actuators exert (after
#: saturation), ``f_ext`` the mean external force on the object over the
#: period that starts at ``t``; ``x_meas``/``v_meas`` what the controller was
#: handed at ``t`` (delayed, if the sensors are).  A controller with an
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
    """A logged closed-loop run: one row per control step."""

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
