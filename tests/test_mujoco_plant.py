"""Validation of the MuJoCo plant: analytic cases and agreement with the rigid plant.

Skipped when MuJoCo is not installed (``pip install -e ".[test,mujoco]"``).
Tolerances are about 3x what was measured (mujoco 4.0.1, RK4, h = 1e-4 s);
the measurements are in docs/mujoco.md.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from scipy.signal import butter, sosfiltfilt  # noqa: E402

from mpc_push.config.scenario import GripConfig, load_scenario  # noqa: E402
from mpc_push.core.model import Params  # noqa: E402
from mpc_push.errors import ParameterError, SimulationError  # noqa: E402
from mpc_push.experiments.runner import build_plant  # noqa: E402
from mpc_push.plants.base import Plant, accepts_external_force  # noqa: E402
from mpc_push.plants.mujoco import MujocoPlant  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
# Distinct values everywhere so that a swapped index or parameter shows.
P = Params(m1=1.0, m2=1.5, mo=0.8, b1=2.0, b2=3.0, c1=5.0, c2=4.0)
FREE = Params(m1=1.0, m2=1.5, mo=0.8, b1=0.0, b2=0.0, c1=0.0, c2=0.0)
H = 1e-4
DT = 1e-3


def hold(plant: MujocoPlant, tau, T: float, f_ext: float = 0.0):
    """Advance with constant actuator forces for ``T`` seconds; return the reports."""
    return [plant.advance(tau, [0.0, 0.0], DT, f_ext=f_ext) for _ in range(round(T / DT))]


def test_is_a_plant_with_contacts_only_between_palms_and_object() -> None:
    plant = MujocoPlant(P, H)
    assert isinstance(plant, Plant) and plant.type == "mujoco"
    assert accepts_external_force(plant)
    m = plant.model
    names = [m.geom(i).name for i in range(m.ngeom)]
    assert sorted(names) == ["object", "palm1", "palm2"]

    def collide(a: str, b: str) -> bool:
        ga, gb = m.geom(a), m.geom(b)
        return bool(ga.contype & gb.conaffinity) or bool(gb.contype & ga.conaffinity)

    assert collide("palm1", "object") and collide("palm2", "object")
    assert not collide("palm1", "palm2")
    assert m.nu == 2 and np.all(m.actuator_gear[:, 0] == 1.0)
    assert not m.actuator_ctrllimited.any()


def test_static_squeeze_holds_still_with_the_commanded_force() -> None:
    plant = MujocoPlant(FREE, H)
    plant.reset(0.0, 0.3, 0.0, [3.0, -3.0])
    reps = hold(plant, [3.0, -3.0], 0.5)
    obs = plant.observe([3.0, -3.0])
    assert obs.contact1 and obs.contact2
    assert obs.F1 == pytest.approx(3.0, rel=1e-6) and obs.F2 == pytest.approx(-3.0, rel=1e-6)
    assert abs(obs.x_o - 0.3) < 1e-9 and abs(obs.v_o) < 1e-8 and abs(obs.a_o) < 1e-6
    # soft contact: penetrated by about 1e-9 m, never separated
    assert -1e-7 < obs.gap1 <= 0.0 and -1e-7 < obs.gap2 <= 0.0
    assert all(r.separated_time == 0.0 and r.impacts == 0 and not r.dropped for r in reps)
    assert reps[-1].min_F1 == pytest.approx(3.0, rel=1e-6)
    assert reps[-1].max_F2 == pytest.approx(-3.0, rel=1e-6)
    assert plant.mean_F1 == pytest.approx(3.0, rel=1e-6)


def test_report_forces_equal_mj_contact_force() -> None:
    """advance() reads the palms' generalized constraint forces; observe() mj_contactForce."""
    plant = MujocoPlant(P, H)
    plant.reset(0.0, 0.0, 0.2, [0.0, 0.0])
    for k in range(50):
        tau = [4.0 + 0.1 * k, -2.0 - 0.05 * k]
        plant.advance(tau, [0.0, 0.0], DT)
    d = plant.data
    obs = plant.observe(tau)  # mj_forward, then mj_contactForce
    assert obs.F1 == pytest.approx(-d.qfrc_constraint[plant._dof1], rel=1e-9, abs=1e-12)
    assert obs.F2 == pytest.approx(-d.qfrc_constraint[plant._dof2], rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("tau", [(6.0, -2.0), (1.0, -4.0)])
def test_common_acceleration_and_palm_forces(tau) -> None:
    """Both palms touching: one body of mass m; F1 = tau1 - m1 a (no b, c), F2 = tau2 - m2 a."""
    plant = MujocoPlant(FREE, H)
    plant.reset(0.0, 0.0, 0.0, [2.0, -2.0])
    hold(plant, [2.0, -2.0], 0.05)  # squeeze first so both contacts are loaded
    hold(plant, tau, 0.2)
    obs = plant.observe(tau)
    a = (tau[0] + tau[1]) / FREE.m
    assert obs.contact1 and obs.contact2
    assert obs.a_o == pytest.approx(a, rel=1e-6)
    assert obs.F1 == pytest.approx(tau[0] - FREE.m1 * a, rel=1e-6)
    assert obs.F2 == pytest.approx(tau[1] - FREE.m2 * a, rel=1e-6)
    assert obs.F1 + obs.F2 == pytest.approx(FREE.mo * a, rel=1e-6)
    assert obs.v_o == pytest.approx(a * 0.2, rel=1e-3)


def test_palm_forces_with_damping_and_stiffness() -> None:
    """``F_i = tau_i - b_i v - c_i x - m_i a`` on the moving, squeezed trio (eq. 2-3)."""
    plant = MujocoPlant(P, H)
    plant.reset(0.0, 0.1, 0.5, [6.0, -3.0])
    for k in range(300):
        tau0 = [6.0 + 0.01 * k, -3.0]
        plant.advance(tau0, [10.0, 0.0], DT)
    tau = [6.0 + 0.01 * 300, -3.0]
    obs = plant.observe(tau)
    a, v, x = obs.a_o, obs.v_o, obs.x_o
    assert obs.F1 == pytest.approx(tau[0] - P.b1 * v - P.c1 * x - P.m1 * a, rel=1e-5)
    assert obs.F2 == pytest.approx(tau[1] - P.b2 * v - P.c2 * x - P.m2 * a, rel=1e-5)
    assert a == pytest.approx((sum(tau) - P.b * v - P.c * x) / P.m, rel=1e-5)


def test_palm_driven_away_separates_with_exactly_zero_force() -> None:
    plant = MujocoPlant(FREE, H)
    plant.reset(0.0, 0.0, 0.0, [3.0, -3.0])
    hold(plant, [3.0, -3.0], 0.05)
    reps = hold(plant, [-2.0, -3.0], 0.1)  # palm 1 pulls: it must let go
    obs = plant.observe([-2.0, -3.0])
    assert not obs.contact1 and obs.F1 == 0.0
    assert obs.gap1 > 1e-3
    assert obs.contact2 and obs.F2 < 0.0
    # the object moves with palm 2 only: F2 = m_o a, a = tau2 / (m2 + m_o)
    a = -3.0 / (FREE.m2 + FREE.mo)
    assert obs.a_o == pytest.approx(a, rel=1e-6)
    assert obs.F2 == pytest.approx(FREE.mo * a, rel=1e-6)
    assert reps[-1].min_F1 == 0.0 and reps[-1].separated_time == pytest.approx(DT)
    assert reps[-1].max_gap == pytest.approx(obs.gap1, rel=1e-2)
    assert sum(r.separated_time for r in reps) > 0.09


def test_palm_coming_back_hits_and_pushes_again() -> None:
    plant = MujocoPlant(FREE, H)
    plant.reset(0.0, 0.0, 0.0, [3.0, -3.0])
    hold(plant, [3.0, -3.0], 0.02)
    hold(plant, [-2.0, -3.0], 0.03)
    reps = hold(plant, [8.0, -3.0], 0.2)
    obs = plant.observe([8.0, -3.0])
    assert sum(r.impacts for r in reps) >= 1
    assert obs.contact1 and obs.contact2 and obs.F1 > 0.0


def test_external_force_on_the_object() -> None:
    plant = MujocoPlant(FREE, H)
    plant.reset(0.0, 0.0, 0.0, [3.0, -3.0])
    hold(plant, [3.0, -3.0], 0.05, f_ext=2.0)
    obs = plant.observe([3.0, -3.0], f_ext=2.0)
    a = 2.0 / FREE.m
    assert obs.a_o == pytest.approx(a, rel=1e-6)
    assert obs.F1 + obs.F2 + 2.0 == pytest.approx(FREE.mo * a, rel=1e-6)


GRIP = GripConfig(mu=0.5, gravity=9.81)
HELD = Params(m1=1.0, m2=1.0, mo=0.5, b1=1.0, b2=1.0, c1=1.0, c2=1.0)
THRESHOLD = HELD.mo * GRIP.gravity / (2 * GRIP.mu)  # 4.905 N


def test_held_holds_above_the_friction_threshold() -> None:
    F = 1.05 * THRESHOLD
    plant = MujocoPlant(HELD, H, variant="held", grip=GRIP)
    plant.reset(0.0, 0.0, 0.0, [F, -F])
    reps = hold(plant, [F, -F], 0.5)
    z_mid = plant.z_o
    reps += hold(plant, [F, -F], 0.5)
    assert not any(r.dropped for r in reps) and plant.drop_time is None
    assert abs(plant.z_o) < 1e-5  # settles within microns: static friction holds
    assert abs(plant.z_o - z_mid) < 1e-6  # creep about 7e-8 m/s
    assert plant.observe([F, -F]).F1 == pytest.approx(F, rel=1e-6)


def test_held_slips_below_the_threshold_at_the_coulomb_rate() -> None:
    F = 0.95 * THRESHOLD
    plant = MujocoPlant(HELD, H, variant="held", grip=GRIP)
    plant.reset(0.0, 0.0, 0.0, [F, -F])
    hold(plant, [F, -F], 0.2)
    # kinetic friction 2 mu F < m_o g: z = -1/2 (g - 2 mu F / m_o) t^2
    a = GRIP.gravity - 2 * GRIP.mu * F / HELD.mo
    assert plant.z_o == pytest.approx(-0.5 * a * 0.2**2, rel=0.05)
    reps = hold(plant, [F, -F], 0.6)
    assert any(r.dropped for r in reps)
    t_drop = np.sqrt(2 * plant.drop_distance / a)
    assert plant.drop_time == pytest.approx(t_drop, rel=0.05)


def test_held_drop_when_no_palm_touches() -> None:
    plant = MujocoPlant(HELD, H, variant="held", grip=GRIP)
    plant.reset(0.0, 0.0, 0.0, [0.0, 0.0])
    reps = hold(plant, [-1.0, 1.0], 0.1)  # both palms open: free fall
    assert any(r.dropped for r in reps)
    assert plant.drop_time == pytest.approx(0.05, abs=3e-3)  # drop_no_contact after opening


@pytest.mark.slow
def test_grip_margin_run_drops_after_the_threshold_and_ends_cleanly(shipped_run) -> None:
    path = ROOT / "configs" / "grip_margin.yaml"
    sc = load_scenario(path)
    assert isinstance(build_plant(sc), MujocoPlant)
    res = shipped_run(path, "paper-actual")
    log = res.log
    assert sc.duration > 3.6  # the drop ends the run
    # F_I_d crosses the threshold at 3.05 s; the object slides 5 cm by ~3.47 s
    assert log.failure is None and log.drop_time is not None
    assert 3.3 < log.drop_time < 3.55
    assert len(log) == round(log.drop_time / sc.control.timestep)
    assert res.metrics["dropped"] == 1.0
    c = log.columns
    before = c["t"] < 3.0
    assert np.all(np.abs(c["F_I"][before][500:] - c["F_I_d"][before][500:]) < 0.01)


def lowpass(x: np.ndarray, fc: float = 50.0) -> np.ndarray:
    return sosfiltfilt(butter(2, fc, fs=1.0 / DT, output="sos"), x)


@pytest.mark.slow
def test_agrees_with_the_rigid_plant_on_paper_nominal(shipped_run) -> None:
    """paper_nominal, paper-desired, rigid vs MuJoCo slide (measured: 3.4e-9 m, 2.3e-8 m/s,
    raw forces 1.9e-4 N in the first period and 2.9e-5 N after 10 ms, filtered 3.8e-5 N)."""
    path = ROOT / "configs" / "paper_nominal.yaml"
    mujoco_path = ROOT / "configs" / "paper_nominal_mujoco.yaml"
    nominal, on_mujoco = load_scenario(path), load_scenario(mujoco_path)
    # the shipped MuJoCo config is paper_nominal with the plant swapped
    assert on_mujoco.plant.type == "mujoco" and on_mujoco.plant.variant == "slide"
    same = {"name", "description", "plant", "controllers"}
    assert on_mujoco.model_dump(exclude=same) == nominal.model_dump(exclude=same)
    assert on_mujoco.plant.params == nominal.plant.params
    assert on_mujoco.controllers["paper-desired"] == nominal.controllers["paper-desired"]
    rigid = shipped_run(path, "paper-desired")
    soft = shipped_run(mujoco_path, "paper-desired")
    a, b = rigid.log.columns, soft.log.columns
    assert soft.log.failure is None and len(soft.log) == len(rigid.log)
    late = a["t"] >= 0.01
    assert np.max(np.abs(a["x_o"] - b["x_o"])) < 1e-8
    assert np.max(np.abs(a["v_o"] - b["v_o"])) < 1e-7
    for k in ("F1", "F2", "F_I"):
        assert np.max(np.abs(a[k] - b[k])) < 1e-3, k
        assert np.max(np.abs(a[k][late] - b[k][late])) < 1e-4, k
        assert np.max(np.abs(lowpass(a[k]) - lowpass(b[k]))) < 1e-4, k
    assert soft.metrics["separation_time"] == 0.0 and soft.metrics["impacts"] == 0.0
    assert soft.metrics["min_F1"] >= 0.0 and soft.metrics["max_F2"] <= 0.0
    # the plant's error is far below the controller's own tracking error
    assert soft.metrics["max_abs_position_error"] == pytest.approx(
        rigid.metrics["max_abs_position_error"], rel=1e-3
    )


def test_paper_nominal_mujoco_config_builds_the_slide_plant() -> None:
    sc = load_scenario(ROOT / "configs" / "paper_nominal_mujoco.yaml")
    plant = build_plant(sc)
    assert isinstance(plant, MujocoPlant) and plant.variant == "slide"
    assert set(sc.controllers) == {"paper-desired", "paper-actual", "mpc"}


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"variant": "held"}, "variant 'held' needs grip"),
        ({"variant": "tilted"}, "variant: expected one of"),
        ({"integrator": "leapfrog"}, "integrator: expected one of"),
        (
            {"grip": GripConfig(mu=0.5), "variant": "held", "drop_distance": 0.0},
            "drop_distance: must be > 0",
        ),
    ],
)
def test_bad_construction_is_rejected(kwargs, match) -> None:
    with pytest.raises(ParameterError, match=match):
        MujocoPlant(P, H, **kwargs)


def test_bad_calls_are_rejected() -> None:
    plant = MujocoPlant(P, H)
    with pytest.raises(SimulationError, match="call reset"):
        plant.observe([0.0, 0.0])
    plant.reset(0.0, 0.0, 0.0, [0.0, 0.0])
    with pytest.raises(ParameterError, match="not a multiple of the plant timestep"):
        plant.advance([0.0, 0.0], [0.0, 0.0], 1.5e-4)
    with pytest.raises(ParameterError, match="tau0: expected two numbers"):
        plant.advance([0.0], [0.0, 0.0], DT)
    with pytest.raises(SimulationError, match="non-finite f_ext"):
        plant.advance([0.0, 0.0], [0.0, 0.0], DT, f_ext=float("nan"))
    with pytest.raises(ParameterError, match="params: expected Params"):
        MujocoPlant({"m1": 1.0}, H)  # type: ignore[arg-type]


def test_a_mujoco_warning_ends_the_run_instead_of_a_silent_reset() -> None:
    plant = MujocoPlant(P, H)
    plant.reset(0.0, 0.0, 0.0, [0.0, 0.0])
    plant.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number = 1  # as after a blow-up
    with pytest.raises(SimulationError, match=r"MuJoCo warned \(mjWARN_BADQACC\)"):
        plant.advance([0.0, 0.0], [0.0, 0.0], DT)
