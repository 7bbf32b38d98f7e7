"""Settings of the MPC controller: the YAML ``type: mpc`` block, validated.

Pure pydantic: reading a scenario imports this module, never the solver.
The controllers that use them are :mod:`mpc_push.controllers.mpc.controller`
(``type: mpc``, OSQP) and :mod:`mpc_push.controllers.mpc.cvxpy_reference`
(``type: mpc-cvxpy``, the same settings).
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, field_validator, model_validator

from mpc_push.controllers.mpc.adaptive_settings import AdaptiveSettings
from mpc_push.estimation.settings import EstimatorSettings

PositiveFloat = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
NonNegativeFloat = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]


# ---------------------------------------------------------------------------
# Settings
# ---------------------------------------------------------------------------


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class MpcWeights(_Frozen):
    """Cost weights, natural units; the cost ``J`` is dimensionless.

    Each quadratic weight ``w`` also fixes the scaling of its QP variable,
    ``S = 1/sqrt(w)``: a deviation of ``S`` costs 1.  The defaults weight the
    motion error's derivatives equally at 31.6 rad/s (1 mm ~ 31.6 mm/s ~
    1 m/s^2 ~ 31.6 m/s^3) and put the force loop at 50 rad/s (1 N ~ 50 N/s).
    """

    position: PositiveFloat = Field(1.0e6, description="on (x_o - x_d)^2 [1/m^2]")
    velocity: PositiveFloat = Field(1.0e3, description="on (x_o' - x_d')^2 [s^2/m^2]")
    acceleration: PositiveFloat = Field(1.0, description="on (x_o'' - x_d'')^2 [s^4/m^2]")
    force: PositiveFloat = Field(
        1.0,
        description="on (F1 - F1_d)^2, F1_d = eq. 21 on the reference acceleration [1/N^2]",
    )
    input: tuple[PositiveFloat, PositiveFloat] = Field(
        (1.0e-3, 4.0e-4),
        description="on (v1 - v1_ref)^2 [s^6/m^2] (jerk), (v2 - v2_ref)^2 [s^2/N^2] (F1 rate)",
    )
    grip_l1: PositiveFloat = Field(
        500.0,
        description="exact L1 penalty on each grip slack, per step [1/N]; "
        "see mpc_push/controllers/mpc/problem.py",
    )
    grip_quadratic: NonNegativeFloat = Field(
        0.1, description="small quadratic penalty on each grip slack, per step [1/N^2]"
    )


class MpcConstraints(_Frozen):
    """Hard constraints (forces in N, rates in N/s)."""

    F_min: NonNegativeFloat = Field(
        0.0, description="push-only bound: F1 >= F_min and -F2 >= F_min at every predicted step [N]"
    )
    back_off: NonNegativeFloat = Field(
        0.02, description="added to F_min on the first predicted step, for the solver tolerance [N]"
    )
    tau_max: PositiveFloat | None = Field(
        None, description="actuator force limit |tau_i| <= tau_max [N]; null = none"
    )
    rate_max: PositiveFloat | None = Field(
        None, description="actuator rate limit |u_i| = |tau_i'| <= rate_max [N/s]; null = none"
    )
    mass_uncertainty: NonNegativeFloat = Field(
        0.0,
        description="the true object mass may differ from the model's by up to +- this [kg], "
        "< m_o; > 0 writes the push-only and grip rows for both extremes (robust); 0 = trust the model",
    )
    terminal: Literal["none", "rest"] = Field(
        "none",
        description="terminal set: none, or rest (object at rest at step N, back_off at every step): "
        "recursive feasibility with tau_max/rate_max, at a small feasible set (docs/mpc_guarantees.md)",
    )


#: Keys of ``solver`` that are OSQP's own: refused with ``backend: daqp``.
OSQP_ONLY_KEYS = (
    "eps_abs",
    "eps_rel",
    "polish",
    "rho",
    "adaptive_rho",
    "check_termination",
    "accept_inaccurate",
)


class MpcSolverSettings(_Frozen):
    """QP solver settings (tolerances are in the QP's scaled units, see MpcWeights).

    ``backend`` picks the solver: ``osqp`` (the default; ADMM on the sparse QP,
    :mod:`mpc_push.controllers.mpc.solver`) or ``daqp`` (a dual active-set
    solver on the condensed dense QP, exact, hot-started from the previous
    working set: :mod:`mpc_push.controllers.mpc.daqp_solver`).  With ``daqp``
    the OSQP-only keys (:data:`OSQP_ONLY_KEYS`) are refused when set to
    anything but their default (the resolved scenario a run writes spells
    every key out, with the defaults, and must read back); ``max_iter`` is its
    iteration limit (active-set changes: a cold start needs a few per horizon
    step with active rows, so raise it for long horizons), ``time_limit`` and
    ``warm_start`` keep their meaning.
    """

    backend: Literal["osqp", "daqp"] = Field(
        "osqp", description="QP solver: osqp (ADMM, sparse) or daqp (active set, condensed, exact)"
    )
    eps_abs: PositiveFloat = Field(1e-3, description="absolute tolerance [scaled units]")
    eps_rel: NonNegativeFloat = Field(1e-3, description="relative tolerance [-]")
    max_iter: int = Field(200, ge=1, description="iteration limit per solve [-]")
    polish: bool = Field(
        False, description="polish the ADMM solution (near-exact, slower: benchmarks/bench_mpc.py)"
    )
    time_limit: NonNegativeFloat = Field(0.0, description="wall-time limit per solve [s]; 0 = none")
    rho: PositiveFloat | None = Field(None, description="ADMM step size rho [-]; null = OSQP's default")
    adaptive_rho: bool = Field(True, description="let OSQP adapt rho (refactorises when it does)")
    check_termination: int = Field(
        5, ge=0, description="check convergence every this many iterations [-]; 0 = never"
    )
    warm_start: bool = Field(True, description="start each solve from the previous solution")
    accept_inaccurate: bool = Field(
        True, description="apply a 'solved inaccurate' result (first move still projected)"
    )

    @field_validator(*OSQP_ONLY_KEYS)
    @classmethod
    def _osqp_keys_with_osqp(cls, value: Any, info: ValidationInfo) -> Any:
        # runs only on keys given (``backend`` is declared first, so it is in ``info.data``);
        # a key at its default is what a written-out scenario holds: accepted
        backend = info.data.get("backend", "osqp")
        name = info.field_name
        if backend != "osqp" and name is not None and value != cls.model_fields[name].default:
            raise ValueError(f"OSQP's setting, not used by backend {backend}; remove it")
        return value


class MpcSettings(_Frozen):
    """Settings of the MPC controller (YAML: ``type: mpc``).

    Every key, with its default::

        controllers:
          mpc:
            type: mpc
            horizon: 20                # N [steps]: 20 ms at dt = 1 ms
            weights:
              position: 1.0e6          # [1/m^2]
              velocity: 1.0e3          # [s^2/m^2]
              acceleration: 1.0        # [s^4/m^2]
              force: 1.0               # [1/N^2] on F1 - F1_d
              input: [1.0e-3, 4.0e-4]  # [s^6/m^2] jerk, [s^2/N^2] F1 rate
              grip_l1: 500.0           # [1/N] exact penalty on the grip deficit
              grip_quadratic: 0.1      # [1/N^2]
            constraints:
              F_min: 0.0               # [N] F1 >= F_min, -F2 >= F_min
              back_off: 0.02           # [N] extra on the first step
              tau_max: null            # [N] |tau_i| limit, null = none
              rate_max: null           # [N/s] |u_i| limit, null = none
              mass_uncertainty: 0.0    # [kg] robust rows for m_o +- this; 0 = trust the model
              terminal: none           # none | rest (docs/mpc_guarantees.md)
            solver:
              backend: osqp            # osqp | daqp (active set, condensed, exact)
              eps_abs: 1.0e-3          # scaled units (osqp only, as eps_rel, polish, rho,
                                       # adaptive_rho, check_termination, accept_inaccurate)
              eps_rel: 1.0e-3
              max_iter: 200
              polish: false
              time_limit: 0.0          # [s], 0 = none
              rho: null                # null = OSQP's default (0.1)
              adaptive_rho: true
              check_termination: 5
              warm_start: true
              accept_inaccurate: true
            plan_fresh_steps: 5        # [steps]
            delay_compensation: 0      # [control periods] known sensor delay to predict across
            adaptive: {}               # all off (mass, robust, disturbance, least squeeze)
            estimator: null            # Kalman estimate instead of the raw measurement (docs/estimation.md)
    """

    type: Literal["mpc"] = Field("mpc", description="controller kind: this MPC")
    horizon: int = Field(20, ge=1, description="prediction horizon N [control steps]")
    weights: MpcWeights = Field(default_factory=MpcWeights, description="cost weights")
    constraints: MpcConstraints = Field(default_factory=MpcConstraints, description="hard constraints")
    solver: MpcSolverSettings = Field(
        default_factory=MpcSolverSettings, description="QP solver (osqp or daqp) and its settings"
    )
    plan_fresh_steps: int = Field(
        5,
        ge=0,
        description="steps a shifted old plan may stand in for failed solves, < horizon [steps]",
    )
    delay_compensation: int = Field(
        0,
        ge=0,
        le=1000,
        description="known measurement delay the controller predicts across with its own model "
        "and commands [control periods]; 0 = none",
    )
    estimator: EstimatorSettings | None = Field(
        None,
        description="act on a Kalman estimate (state, delay, identified mass) instead of the raw "
        "measurement; null = the raw measurement (docs/estimation.md)",
    )
    adaptive: AdaptiveSettings = Field(
        default_factory=AdaptiveSettings,
        description="the adaptive MPC: identified mass, robust interval, offset-free, least squeeze "
        "(mpc_push/controllers/mpc/adaptive.py); the defaults change nothing",
    )

    @model_validator(mode="before")
    @classmethod
    def _cap_default_fresh_steps(cls, data: Any) -> Any:
        # The default plan_fresh_steps (5) cannot apply to a horizon of 5 or less: it is
        # capped at horizon - 1 here, as a value, so that the resolved settings (which spell
        # every key out) read back (the capped value is what the controller uses anyway).
        if isinstance(data, dict) and "plan_fresh_steps" not in data:
            horizon = data.get("horizon")
            default = cls.model_fields["plan_fresh_steps"].default
            if type(horizon) is int and 1 <= horizon <= default:
                return {**data, "plan_fresh_steps": horizon - 1}
        return data

    @model_validator(mode="after")
    def _fresh_within_horizon(self) -> MpcSettings:
        # A plan has N steps: reusing it N or more steps on is impossible.  Set
        # explicitly, that is an error; the default is capped (above, and in fresh_steps).
        if "plan_fresh_steps" in self.model_fields_set and self.plan_fresh_steps >= self.horizon:
            raise ValueError(
                f"plan_fresh_steps must be < horizon ({self.horizon}), got {self.plan_fresh_steps}"
            )
        return self

    @property
    def fresh_steps(self) -> int:
        """``plan_fresh_steps`` capped at ``horizon - 1`` (only the default can exceed it)."""
        return min(self.plan_fresh_steps, self.horizon - 1)


class MpcCvxpySettings(MpcSettings):
    """Settings of the cvxpy MPC (YAML: ``type: mpc-cvxpy``): every key of ``type: mpc``.

    The same QP written readably in cvxpy and solved by Clarabel each step
    (:mod:`mpc_push.controllers.mpc.cvxpy_reference`): slow, for prototyping
    a change to the QP.  Of ``solver``, only ``accept_inaccurate`` applies;
    the other keys are OSQP's and are ignored; ``backend`` must stay ``osqp``
    (the solver here is Clarabel, whatever it says).
    """

    type: Literal["mpc-cvxpy"] = Field(  # type: ignore[assignment]
        "mpc-cvxpy", description="controller kind: the MPC's QP in cvxpy (slow, readable)"
    )

    @field_validator("solver")
    @classmethod
    def _no_backend(cls, value: MpcSolverSettings) -> MpcSolverSettings:
        if value.backend != "osqp":
            raise ValueError(
                f"backend: {value.backend} is for type mpc; type mpc-cvxpy always solves with Clarabel"
            )
        return value
