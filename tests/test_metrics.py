"""Metrics from logs (slip, role swaps, settling, the error bound) and the metric registry."""

import csv
import itertools
import json
import math
import pickle
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from mpc_push_cli.main import SUMMARY_KEYS

from mpc_push.config.scenario import load_scenario
from mpc_push.core.bound import interaction_force_error_bound
from mpc_push.core.planner import plan_F1
from mpc_push.experiments.runner import run_controller
from mpc_push.experiments.sweep import SUCCESS_ZERO_METRICS
from mpc_push.experiments.sweep import TIMING_METRIC as SWEEP_TIMING_METRIC
from mpc_push.metrics.compute import (
    degradation,
    fallback_metrics,
    role_swaps,
    separation_magnitudes,
    settling_time,
    slip_metrics,
)
from mpc_push.metrics.registry import (
    DEGRADED_FALLBACK_SHARE,
    ENGINE_TOLERANCE,
    METRICS,
    REPORT_TABLE,
    RUN_SUMMARY,
    SWEEP_DEFAULT,
    Better,
    GoldenBasis,
    RunMetrics,
    Tolerance,
    UnregisteredMetricError,
    golden_mismatches,
    is_registered,
    spec,
    timing_pattern,
)
from mpc_push.reporting.compare import TABLE, augment_metrics, best_marks
from mpc_push.reporting.sweep import DEFAULT_METRICS
from mpc_push.sim.log import RunLog


def test_no_slip_when_the_squeeze_carries_the_weight() -> None:
    F = np.full(1000, 10.0)  # mu (F1 - F2) = 0.5 * 20 = 10 N >= m_o g = 9.81 N
    m = slip_metrics(F, -F, 1e-3, mo=1.0, mu=0.5, gravity=9.81)
    assert m["slip_time"] == 0.0 and m["slip_distance"] == 0.0 and math.isnan(m["slip_onset"])
    assert m["min_grip_margin"] == pytest.approx(10.0 - 9.81)


def test_slip_distance_matches_constant_deceleration_free_fall() -> None:
    dt, T = 1e-4, 0.5
    F = np.full(int(T / dt), 4.0)  # capacity 4 N < 9.81 N: net downward 5.81 m/s^2
    m = slip_metrics(F, -F, dt, mo=1.0, mu=0.5, gravity=9.81)
    a = 9.81 - 4.0
    assert m["slip_time"] == pytest.approx(T)
    assert m["slip_distance"] == pytest.approx(0.5 * a * T * T, rel=2e-3)
    assert m["grip_deficit_time"] == pytest.approx(T)
    assert m["slip_onset"] == 0.0


def test_slip_stops_when_grip_returns() -> None:
    dt = 1e-3
    F = np.concatenate([np.full(100, 0.0), np.full(900, 30.0)])  # 0.1 s free fall, then strong grip
    m = slip_metrics(F, -F, dt, mo=1.0, mu=0.5, gravity=9.81)
    # falls 0.1 s (v = 0.981 m/s), then decelerates at 30 - 9.81 = 20.19 m/s^2: stops in ~0.049 s
    assert m["slip_time"] == pytest.approx(0.1 + 0.981 / 20.19, abs=2e-3)
    expected = 0.5 * 9.81 * 0.1**2 + 0.981**2 / (2 * 20.19)
    assert m["slip_distance"] == pytest.approx(expected, rel=0.03)


def test_role_swaps_and_settling() -> None:
    t = np.linspace(0, 4, 4001)
    a = -np.sin(np.pi * t)
    F1 = 5 + np.maximum(a, 0)
    F2 = -5 + np.minimum(a, 0)
    assert role_swaps(F1, F2) == 3
    err = np.exp(-2 * t)
    assert settling_time(t, err, 0.01) == pytest.approx(math.log(100) / 2, abs=2e-3)
    assert math.isnan(settling_time(t, np.ones_like(t), 0.01))


# ---------------------------------------------------------------------------
# The registry, the typed result and everything derived from them
# ---------------------------------------------------------------------------

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
RESULTS = Path(__file__).resolve().parents[1] / "results"


@cache
def short_runs(config: str) -> dict[str, RunMetrics]:
    """Every controller of ``config`` for 0.3 s: the report's metrics (the run's plus the bound)."""
    sc = load_scenario(CONFIGS / f"{config}.yaml", ["duration=0.3"])
    if sc.plant.type == "mujoco":
        pytest.importorskip("mujoco")
    return {name: augment_metrics(run_controller(sc, name)) for name in sc.controllers}


def committed_metrics(scenario: str, controller: str) -> dict[str, float | None]:
    with (RESULTS / scenario / "metrics.csv").open() as fh:
        return {
            r["metric"]: (float(r["value"]) if r["value"] else None)
            for r in csv.DictReader(fh)
            if r["controller"] == controller
        }


def all_registered_keys() -> set[str]:
    """The exact entries plus every key the shipped runs produced (controller families resolved)."""
    keys = set(METRICS)
    for path in RESULTS.glob("*/metrics.csv"):
        with path.open() as fh:
            keys |= {r["metric"] for r in csv.DictReader(fh)}
    return keys


@pytest.mark.parametrize("config", ["paper_nominal", "grip_slip", "grip_margin"])
def test_registry_covers_every_metric_a_run_reports(config: str) -> None:
    runs = short_runs(config)
    for name, m in runs.items():
        assert isinstance(m, RunMetrics)
        unregistered = [k for k in m if not is_registered(k)]
        assert not unregistered, f"{config}/{name}: {unregistered}"
    keys = set().union(*runs.values())
    assert "error_bound_excess" in keys and "wall_time" in keys
    assert any(k.startswith("controller.") for k in keys)  # the MPC's own metrics are covered too
    if config.startswith("grip"):
        assert {"slip_time", "min_grip_margin_steady", "measured_drop_height"} <= keys


def test_compute_metrics_returns_the_registered_typed_result() -> None:
    sc = load_scenario(CONFIGS / "grip_slip.yaml", ["duration=0.2"])
    res = run_controller(sc, "mpc")
    assert isinstance(res.metrics, RunMetrics)
    assert all(is_registered(k) for k in res.metrics)
    assert res.metrics["wall_time"] == res.log.wall_time  # one definition of wall time: the loop's


def test_unregistered_metrics_cannot_appear() -> None:
    for key in ("bogus", "controller.bogus", "controller.step_time_us_p42", "max_gap_steady"):
        assert not is_registered(key)
        with pytest.raises(UnregisteredMetricError, match="registry.py"):
            RunMetrics({"max_gap": 0.0, key: 1.0})


def test_run_metrics_is_a_read_only_mapping() -> None:
    m = RunMetrics({"max_gap": 0.25, "impacts": 2})
    assert m == {"max_gap": 0.25, "impacts": 2.0} and dict(m) == {"max_gap": 0.25, "impacts": 2.0}
    assert m.get("slip_time") is None and list(m) == ["max_gap", "impacts"]
    assert type(m["impacts"]) is float
    with pytest.raises(TypeError):
        m["max_gap"] = 1.0  # type: ignore[index]
    assert pickle.loads(pickle.dumps(m)) == m  # runs travel to figure and sweep workers
    more = m.with_values({"slip_time": 0.0})
    assert set(more) == {"max_gap", "impacts", "slip_time"} and set(m) == {"max_gap", "impacts"}
    assert m.spec("max_gap").unit == "m"


def test_every_label_carries_its_unit_and_every_entry_a_definition() -> None:
    for key in sorted(all_registered_keys()):
        s = spec(key)
        assert s.key == key
        assert s.unit and s.title == f"{s.label} [{s.unit}]", key
        assert "[" not in s.label, f"{key}: the unit belongs in `unit`, not in the label"
        assert s.definition and "\n" not in s.definition and "{" not in s.definition + s.label, key
        assert s.steady == key.endswith("_steady"), key
        assert (s.golden_tolerance is None) == s.timing, key


def test_timing_detection_matches_the_measured_metrics() -> None:
    timing = {k for k in all_registered_keys() if spec(k).timing}
    assert timing == {"wall_time"} | {
        f"controller.{n}_us_{s}"
        for n in ("step_time", "osqp_run_time", "daqp_run_time")
        for s in ("p50", "p90", "p99", "max")
    } | {f"controller.adaptive_update_us_{s}" for s in ("p50", "max")}
    pattern = timing_pattern()
    assert {k for k in all_registered_keys() if pattern.search(k)} == timing
    assert SWEEP_TIMING_METRIC.pattern == pattern.pattern


def test_derived_tables_list_only_registered_metrics() -> None:
    assert [k for k, _, _ in TABLE] == list(REPORT_TABLE)
    for key, label, better in TABLE:
        assert label == spec(key).title and better is spec(key).better
    assert SUMMARY_KEYS == tuple((k, spec(k).title) for k in RUN_SUMMARY)
    assert DEFAULT_METRICS == tuple((k, spec(k).title) for k in SWEEP_DEFAULT)
    assert set(SUCCESS_ZERO_METRICS) == {"separation_time", "slip_time", "dropped"}
    for view in (REPORT_TABLE, RUN_SUMMARY, SWEEP_DEFAULT, SUCCESS_ZERO_METRICS):
        assert all(is_registered(k) for k in view)


def test_best_marks_follow_the_registry_direction() -> None:
    vals = [3.0, -1.0, 0.5, math.nan]
    assert best_marks(vals, Better.LOWER) == [False, True, False, False]
    assert best_marks(vals, Better.HIGHER) == [True, False, False, False]
    assert best_marks(vals, Better.ZERO) == [False, False, True, False]
    assert best_marks(vals, Better.NONE) == [False] * 4
    assert best_marks([1.0, None], Better.LOWER) == [False, False]  # one finite value: no best


def test_golden_comparison_fails_beyond_a_tolerance() -> None:
    want = committed_metrics("paper_initial_error", "mpc")
    fresh = {k: (math.nan if v is None else v) for k, v in want.items()}
    assert golden_mismatches(want, fresh) == []

    key = "max_abs_position_error_steady"
    tol = spec(key).golden_tolerance
    assert tol is not None and want[key]
    w = want[key]
    assert w is not None
    inside = max(0.5 * tol.rel * abs(w), 0.5 * tol.absolute)
    outside = max(2 * tol.rel * abs(w), 2 * tol.absolute)
    assert golden_mismatches(want, {**fresh, key: w + inside}) == []
    problems = golden_mismatches(want, {**fresh, key: w + outside})
    assert len(problems) == 1 and problems[0].startswith(key)

    assert golden_mismatches(want, {**fresh, "wall_time": 1e6}) == []  # timing: never compared
    assert golden_mismatches(want, {**fresh, "separation_time": math.nan})  # a value is not n/a
    assert golden_mismatches(want, {**fresh, "drop_time": 0.1})  # committed n/a: only n/a reproduces it
    dropped = {k: v for k, v in fresh.items() if k != "impacts"}
    assert any("metric set changed" in p for p in golden_mismatches(want, dropped))


def test_wider_bases_never_narrow_a_tolerance() -> None:
    """Every metric: strict <= engine <= capped CPU, in both parts; timing: never compared."""
    engine, cpu = GoldenBasis(engine=True), GoldenBasis(capped_cpu=True)
    for key in sorted(all_registered_keys()):
        s = spec(key)
        tols = [s.tolerance_for(b) for b in (GoldenBasis(), engine, cpu, GoldenBasis(True, True))]
        if s.timing:
            assert tols == [None] * 4, key
            continue
        strict, eng, capped, both = tols
        assert strict == s.tolerance == s.golden_tolerance, key
        assert strict is not None and eng is not None and capped is not None, key
        for narrow, wide in ((strict, eng), (eng, capped)):
            assert narrow.rel <= wide.rel and narrow.absolute <= wide.absolute, key
        assert both == capped, key


ENGINE_DRIFT = RESULTS / "bench" / "engine_drift.json"
#: The margin the registry states for every engine tolerance over the measured drift.
ENGINE_MARGIN = 3.0


@cache
def _drift_pairs() -> tuple[tuple[str, str, str, float | None, float | None], ...]:
    """(metric, where, which pair, a, b): every value under every two MuJoCo releases
    benchmarks/engine_drift.py measured, and each committed value of a shipped case against each."""
    runs = json.loads(ENGINE_DRIFT.read_text())["runs"]
    out = []
    for case in runs[0]["cases"]:
        for ctrl in runs[0]["cases"][case]["controllers"]:
            tables = [(r["versions"]["mujoco"], r["cases"][case]["controllers"][ctrl]) for r in runs]
            for key in sorted(set().union(*(t for _, t in tables))):
                for (la, ta), (lb, tb) in itertools.combinations(tables, 2):
                    out.append((key, f"{case}/{ctrl}", f"{la} vs {lb}", ta.get(key), tb.get(key)))
            want = {} if "/" in case else committed_metrics(case, ctrl)  # a drawn variant: none
            for key, w in want.items():
                for label, t in tables:
                    if key in t:  # a metric the measured code did not have yet is not a drift
                        out.append((key, f"{case}/{ctrl}", f"committed vs {label}", w, t[key]))
    return tuple(out)


def test_engine_tolerances_cover_the_measured_drift_with_the_stated_margin() -> None:
    """3 times every difference benchmarks/engine_drift.py measured between MuJoCo releases (and
    between the committed results and each release) is within the metric's engine tolerance, with
    either value as the committed one: the registry's statement, checked on the measurement."""
    engine = GoldenBasis(engine=True)
    pairs = _drift_pairs()
    assert len(pairs) > 10_000
    outside = []
    for key, where, which, a, b in pairs:
        tol = spec(key).tolerance_for(engine)
        if tol is None:
            continue
        if (a is None) != (b is None):
            outside.append(f"{key} {where} {which}: {a} vs {b} (n/a under one)")
        elif a is not None and b is not None:
            allowed = max(tol.rel * min(abs(a), abs(b)), tol.absolute)
            if ENGINE_MARGIN * abs(a - b) > allowed:
                outside.append(f"{key} {where} {which}: {a!r} vs {b!r} ({tol})")
    assert not outside, f"{len(outside)} pairs: " + "; ".join(outside[:10])


def test_the_default_engine_tolerance_is_derived_from_the_default_metrics_drift() -> None:
    """The metrics at the default engine tolerance (not chaotic) moved at most 2.6e-6 relative between
    releases; the default, 1e-4, is 38 times that, as the registry states: a new measurement that
    moves this ratio out of [30, 100] asks for the default to be derived again."""
    engine = GoldenBasis(engine=True)
    worst = 0.0
    for key, _, _, a, b in _drift_pairs():
        s = spec(key)
        if s.timing or s.engine_tolerance != ENGINE_TOLERANCE or a is None or b is None:
            continue
        tol = s.tolerance_for(engine)
        assert tol is not None
        if abs(a - b) > tol.absolute and min(abs(a), abs(b)) > 0:
            worst = max(worst, abs(a - b) / min(abs(a), abs(b)))
    assert worst > 0 and 30 <= ENGINE_TOLERANCE.rel / worst <= 100, worst


def test_tolerance_uses_the_larger_of_relative_and_absolute() -> None:
    tol = Tolerance(rel=1e-6, absolute=1e-9)
    assert tol.accepts(1.0, 1.0 + 9e-7) and not tol.accepts(1.0, 1.0 + 2e-6)
    assert tol.accepts(0.0, 9e-10) and not tol.accepts(0.0, 2e-9)
    assert tol.accepts(None, math.nan) and tol.accepts(None, None) and not tol.accepts(None, 0.0)
    assert not tol.accepts(1.0, math.nan) and not tol.accepts(1.0, None)


def test_error_bound_holds_for_any_forces_obeying_newtons_law() -> None:
    rng = np.random.default_rng(3)
    n, mo, true_mass = 20_000, 1.0, 1.7
    a_d, a_o = rng.normal(0, 5, n), rng.normal(0, 5, n)
    F_I_d = rng.uniform(0, 10, n)
    F1 = rng.uniform(0, 30, n)
    F2 = true_mass * a_o - F1  # F1 + F2 = m a on the object
    eI = F_I_d - np.minimum(F1, -F2)
    bound = interaction_force_error_bound(a_d, a_o, F1, F_I_d, model_mass=mo, true_mass=true_mass)
    assert np.all(np.abs(eI) <= bound + 1e-12)
    # tight: with F1 = F1_d and a_o = a_d >= 0 the only term left is |dm| a_o, and it is attained
    F1_d = np.array([plan_F1(a, 0.0, f, 0.0, mo).F1_d for a, f in zip(a_d, F_I_d, strict=True)])
    up = a_d >= 0
    F2 = true_mass * a_d - F1_d
    eI = F_I_d - np.minimum(F1_d, -F2)
    b = interaction_force_error_bound(a_d, a_d, F1_d, F_I_d, model_mass=mo, true_mass=true_mass)
    assert np.allclose(np.abs(eI[up]), b[up])


def test_error_bound_with_an_external_force_needs_its_term_and_holds_with_it() -> None:
    """Section 3.3 with f_ext: F1 + F2 + f = m a; the paper's bound fails, the one with |f| holds."""
    rng = np.random.default_rng(4)
    n, mo, true_mass = 20_000, 1.0, 1.3
    a_d, a_o = rng.normal(0, 5, n), rng.normal(0, 5, n)
    F_I_d, F1, f = rng.uniform(0, 10, n), rng.uniform(0, 30, n), rng.normal(0, 3, n)
    F2 = true_mass * a_o - F1 - f
    eI = np.abs(F_I_d - np.minimum(F1, -F2))
    paper = interaction_force_error_bound(a_d, a_o, F1, F_I_d, model_mass=mo, true_mass=true_mass)
    full = interaction_force_error_bound(a_d, a_o, F1, F_I_d, model_mass=mo, true_mass=true_mass, f_ext=f)
    assert np.any(eI > paper + 1e-6)  # the external force breaks the paper's form
    assert np.all(eI <= full + 1e-12)


@pytest.mark.slow
def test_error_bound_holds_on_the_shipped_disturbance_runs(shipped_run) -> None:
    """On disturbance_step_sine the paper's bound was exceeded by ~2.6 N; with |f_ext| it holds."""
    for name in ("paper-desired", "paper-actual", "mpc"):
        r = augment_metrics(shipped_run(CONFIGS / "disturbance_step_sine.yaml", name))
        assert r["error_bound_excess"] <= 1e-9, name


def test_error_bound_excess_is_rounding_level_on_a_run() -> None:
    m = short_runs("grip_slip")
    assert all(abs(r["error_bound_excess"]) < 1e-9 for r in m.values())


def test_cli_summary_shows_registry_labels_with_units(tmp_path: Path) -> None:
    from click.testing import CliRunner
    from mpc_push_cli.main import main

    cfg = CONFIGS / "paper_nominal.yaml"
    args = ["run", str(cfg), "--controller", "paper-desired", "--out", str(tmp_path), "--set", "duration=0.2"]
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 0, res.output
    for _, title in SUMMARY_KEYS:
        assert title in res.output  # the unit survives the terminal table (no rich markup)


# ---------------------------------------------------------------------------
# Separation magnitudes, the unprojected pull demand, degraded runs, steady RMS
# ---------------------------------------------------------------------------


def _gap_log(gaps_per_period: list[float], separated: list[float], dt: float = 1e-3) -> RunLog:
    """A log with only what separation_magnitudes reads: per period its largest gap and separated time."""
    n = len(gaps_per_period)
    zeros = np.zeros(n)
    cols = {
        "max_gap_step": np.array(gaps_per_period),
        "separated_time": np.array(separated),
        "gap1": zeros,
        "gap2": zeros,
    }
    return RunLog(cols, dt)


def test_separation_magnitudes_count_episodes_and_time_per_threshold() -> None:
    dt = 1e-3
    # episode 1: three periods, gap up to 5e-5 m; episode 2: four periods, up to 2e-3 m; a NaN row (failed)
    gaps = [0, 3e-6, 5e-5, 2e-6, 0, 0, 5e-6, 2e-4, 2e-3, 3e-4, 0, math.nan]
    sep = [0, 6e-4, dt, 5e-4, 0, 0, 4e-4, dt, dt, dt, 0, math.nan]
    m = separation_magnitudes(_gap_log(gaps, sep, dt))
    assert m["separation_count_1um"] == 2 and m["separation_time_1um"] == pytest.approx(np.nansum(sep))
    assert m["separation_count_100um"] == 1 and m["separation_time_100um"] == pytest.approx(3 * dt)
    assert m["separation_count_1mm"] == 1 and m["separation_time_1mm"] == pytest.approx(dt)
    # two excursions above 1 mm with a dip between them are two episodes
    m2 = separation_magnitudes(_gap_log([2e-3, 5e-4, 2e-3], [dt, dt, dt], dt))
    assert m2["separation_count_1mm"] == 2 and m2["separation_count_1um"] == 1
    assert m2["separation_time_1mm"] == pytest.approx(2 * dt)


def test_separation_magnitudes_on_a_separating_run() -> None:
    sc = load_scenario(CONFIGS / "paper_initial_error.yaml", ["duration=0.6"])
    m = run_controller(sc, "paper-desired").metrics  # the desired planner pulls and separates early
    assert m["separation_time"] > 0.1
    assert m["separation_time_1um"] == pytest.approx(m["separation_time"], rel=1e-12)
    assert m["separation_time_1um"] >= m["separation_time_100um"] >= m["separation_time_1mm"] > 0
    assert m["separation_count_1um"] >= 1 and m["max_gap"] > 1e-3
    assert all(spec(f"separation_{w}_{s}") for w in ("time", "count") for s in ("1um", "100um", "1mm"))


def test_the_unprojected_pull_demand_shows_the_projection_at_work() -> None:
    """measurement_delay: the MPC's projection keeps the applied pull at 0 while its QP asks for pull."""
    sc = load_scenario(CONFIGS / "measurement_delay.yaml", ["duration=1.3"])
    mpc = run_controller(sc, "mpc")
    c, m = mpc.log.columns, mpc.metrics
    assert m["max_pull_demand"] == 0.0 and m["controller.projections"] > 0
    # N: what the projection removed (0.08 N by 1.3 s, 15.5 N over the shipped 4 s), far above round-off
    assert m["max_pull_demand_unprojected"] > 1e-3
    assert np.all(c["pull_demand_unprojected"] >= c["pull_demand"])
    paper = run_controller(sc, "paper-desired").log.columns  # no projection: the same column
    assert np.array_equal(paper["pull_demand_unprojected"], paper["pull_demand"], equal_nan=True)


def test_unprojected_equals_applied_pull_demand_when_nothing_is_projected() -> None:
    sc = load_scenario(CONFIGS / "paper_initial_error.yaml", ["duration=0.3"])
    r = run_controller(sc, "mpc")
    assert r.metrics["controller.projections"] == 0
    c = r.log.columns
    assert np.array_equal(c["pull_demand_unprojected"], c["pull_demand"], equal_nan=True)


def test_fallback_share_and_degraded_follow_the_documented_share() -> None:
    assert DEGRADED_FALLBACK_SHARE == 0.05
    assert fallback_metrics({}, 100) == {"degraded": 0.0}  # no fallback counts: never degraded
    assert fallback_metrics({"fallback_total": 5.0}, 100) == {"fallback_share": 0.05, "degraded": 0.0}
    assert fallback_metrics({"fallback_total": 6.0}, 100) == {"fallback_share": 0.06, "degraded": 1.0}
    m = {
        "steps": 100.0,
        "degraded": 1.0,
        "controller.fallback_none": 40.0,
        "controller.fallback_paper": 50.0,
        "controller.fallback_shifted_plan": 10.0,
        "controller.fallback_hold": 0.0,
        "controller.fallback_total": 60.0,
    }
    why = degradation(m)
    assert why is not None and why.fallbacks == (("paper", 50), ("shifted_plan", 10))
    assert why.text().startswith("ran the paper fallback in 50 and the shifted plan fallback in 10 of 100")
    assert degradation({**m, "degraded": 0.0}) is None


def test_an_mpc_on_its_fallback_every_step_is_marked_degraded(tmp_path: Path, infeasible_mpc: Path) -> None:
    import json

    from click.testing import CliRunner
    from mpc_push_cli.main import main

    res = CliRunner().invoke(main, ["run", str(infeasible_mpc), "--out", str(tmp_path / "out")])
    assert res.exit_code == 0, res.output
    doc = json.loads((tmp_path / "out" / "infeasible_mpc" / "mpc" / "metrics.json").read_text())
    m = doc["metrics"]
    assert m["controller.fallback_paper"] == m["steps"] == 200
    assert m["controller.status_primal_infeasible"] == 200
    assert m["degraded"] == 1.0 and m["fallback_share"] == 1.0
    assert doc["degraded"]["fallbacks"] == {"paper": 200} and doc["degraded"]["steps"] == 200
    paper = json.loads((tmp_path / "out" / "infeasible_mpc" / "paper-actual" / "metrics.json").read_text())
    assert paper["degraded"] is None and paper["metrics"]["degraded"] == 0.0
    # the terminal says so before the table
    out = " ".join(res.output.split())  # rich wraps lines at the terminal width
    assert out.index("DEGRADED mpc: ran the paper fallback in 200 of 200 control steps") < out.index(
        "metric [unit]"
    )


def test_rms_position_error_steady_is_the_rms_after_the_transient() -> None:
    sc = load_scenario(CONFIGS / "paper_initial_error.yaml", ["duration=0.8"])
    r = run_controller(sc, "paper-actual")
    c = r.log.columns
    ex = (c["x_d"] - c["x_o"])[c["t"] >= sc.metrics.transient]
    assert r.metrics["rms_position_error_steady"] == pytest.approx(float(np.sqrt(np.mean(ex**2))), rel=1e-12)
    assert r.metrics["rms_position_error_steady"] < r.metrics["rms_position_error"]  # the start is excluded
    assert spec("rms_position_error_steady").steady
