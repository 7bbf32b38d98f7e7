"""What the closed loop knows of its steps before they run: time, reference, external force.

One definition for the stepper (:class:`~mpc_push.sim.loop.ClosedLoop`,
which hands these to the robot and the plant) and its log
(:class:`~mpc_push.sim.log.LogRecorder`, which records them), computed a
chunk of steps at a time on the same grid, so both hold the same floats.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from mpc_push.core.task import Task
from mpc_push.sim.disturbances import Disturbance, mean_external_force

#: The rows of :func:`known_ahead`'s table, in order.
KNOWN_AHEAD: tuple[str, ...] = ("t", "f_ext", "x_d", "v_d", "a_d", "F_I_d")


def known_ahead(
    task: Task, disturbances: Sequence[Disturbance], dt: float, k0: int, m: int
) -> NDArray[np.float64]:
    """Steps ``k0 .. k0 + m - 1`` as a table of shape ``(6, m)``, rows :data:`KNOWN_AHEAD`.

    ``t = k dt`` [s]; ``f_ext`` the mean external force over the period that
    starts then [N] (:func:`~mpc_push.sim.disturbances.mean_external_force`);
    the reference ``x_d``, ``v_d``, ``a_d`` [m, m/s, m/s^2] and the desired
    interaction force ``F_I_d`` [N] at ``t``.
    """
    table = np.empty((len(KNOWN_AHEAD), m))
    t_grid = np.arange(k0, k0 + m) * dt
    ref = task.reference(t_grid)
    table[0] = t_grid
    table[1] = mean_external_force(disturbances, m, dt, k0)
    table[2], table[3], table[4] = ref.x, ref.v, ref.a
    table[5] = task.force_reference(t_grid)[0]
    return table
