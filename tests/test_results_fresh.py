"""results/ cannot go stale: every shipped config's committed metrics are reproduced.

Regenerate with the README's command::

    mpc-push compare configs/*.yaml --out results

The metric set must be unchanged; every metric must match the committed
metrics.csv to its registry tolerance, chosen by what differs between this
build and the one ``results/<scenario>/manifest.json`` records
(:func:`~mpc_push.metrics.registry.golden_basis`, docs/reproducibility.md):
on the same build the strict ``MetricSpec.tolerance`` (rel 1e-6 / abs 1e-9
unless an entry says otherwise); for a MuJoCo scenario under another MuJoCo
release (or an unrecorded one) ``MetricSpec.engine_tolerance``; on another
CPU (or an unrecorded one) the runs whose QP solves reached the iteration
limit at the capped-CPU tolerance.  A scenario compared at a wider tolerance
gives one warning line naming both versions.  Timing metrics (wall time,
solve times) are machine-dependent and not compared.

The fast tests below check that choice and that the wider tolerances still
fail a drift beyond them (tests/test_metrics.py checks that the engine
tolerances cover the drift benchmarks/engine_drift.py measured).
"""

from __future__ import annotations

import csv
import json
import math
import warnings
from collections.abc import Mapping
from pathlib import Path

import pytest

from mpc_push.config.scenario import Scenario, load_scenario
from mpc_push.experiments.outputs import cpu_model, package_versions
from mpc_push.experiments.runner import run_controller
from mpc_push.metrics.registry import (
    CAPPED_CPU_TOLERANCE,
    DEFAULT_TOLERANCE,
    ENGINE_TOLERANCE,
    STRICT,
    GoldenBasis,
    Provenance,
    golden_basis,
    golden_mismatches,
    hits_iteration_cap,
    spec,
    widened_comparison_line,
)
from mpc_push.reporting.compare import augment_metrics

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = sorted((ROOT / "configs").glob("*.yaml"))


class WiderToleranceWarning(UserWarning):
    """A scenario's committed results were compared at a wider tolerance than the strict one."""


def committed(name: str) -> dict[tuple[str, str], float | None]:
    path = ROOT / "results" / name / "metrics.csv"
    if not path.exists():
        pytest.fail(f"{path} is missing: run `mpc-push compare configs/*.yaml --out results`")
    with path.open() as fh:
        return {
            (r["controller"], r["metric"]): (float(r["value"]) if r["value"] else None)
            for r in csv.DictReader(fh)
        }


def made_with(name: str) -> Provenance:
    """The build ``results/<name>/manifest.json`` records (nothing recorded without a manifest)."""
    path = ROOT / "results" / name / "manifest.json"
    return Provenance.of_manifest(json.loads(path.read_text())) if path.exists() else Provenance()


def this_build() -> Provenance:
    return Provenance(mujoco=package_versions()["mujoco"], cpu=cpu_model())


def max_iter(sc: Scenario, controller: str) -> int | None:
    """The QP solver's iteration limit of an ``mpc`` controller (OSQP or DAQP); ``None`` for others."""
    settings = sc.controllers[controller]
    return int(settings.solver.max_iter) if getattr(settings, "type", None) == "mpc" else None


def is_capped(sc: Scenario, controller: str, *runs: Mapping[str, float | None]) -> bool:
    """The run's QP solves reached the iteration limit, in any of ``runs`` (committed, fresh)."""
    return any(hits_iteration_cap(run, max_iter(sc, controller)) for run in runs)


@pytest.mark.slow
@pytest.mark.parametrize("config", CONFIGS, ids=[c.stem for c in CONFIGS])
def test_committed_metrics_are_reproduced(config: Path, shipped_run) -> None:
    sc = load_scenario(config)
    if sc.plant.type == "mujoco":
        pytest.importorskip("mujoco")
    want = committed(sc.name)
    controllers = {c for c, _ in want}
    assert controllers == set(sc.controllers), "results/ was made with other controllers"
    made, here = made_with(sc.name), this_build()
    problems: list[str] = []
    capped: list[str] = []
    for name in sc.controllers:
        # the report's metrics: what metrics.csv holds; the run is shared with the other tests of the session
        got = augment_metrics(shipped_run(config, name))
        committed_run = {m: v for (c, m), v in want.items() if c == name}
        cap = is_capped(sc, name, committed_run, got)
        if cap:
            capped.append(name)
        basis = golden_basis(sc.plant.type, made, here, capped=cap)
        problems += [f"{sc.name}/{name}: {p}" for p in golden_mismatches(committed_run, got, basis)]
    line = widened_comparison_line(sc.name, sc.plant.type, made, here, capped)
    if line is not None:
        warnings.warn(line, WiderToleranceWarning, stacklevel=1)
    assert not problems, "; ".join(problems)


# ---------------------------------------------------------------------------
# The choice of tolerance
# ---------------------------------------------------------------------------

EPYC, XEON = "AMD EPYC 7R13 Processor (x86_64)", "Intel(R) Xeon(R) Platinum 8375C CPU @ 2.90GHz (x86_64)"

#: (plant, made with (mujoco, cpu), here (mujoco, cpu), capped) -> (engine, capped_cpu)
BASIS_CASES = [
    ("mujoco", ("4.2.0", EPYC), ("4.2.0", EPYC), False, False, False),  # same build
    (
        "mujoco",
        ("4.2.0", EPYC),
        ("4.2.0", EPYC),
        True,
        False,
        False,
    ),  # same CPU: capped, yet bit-identical
    ("rigid", ("3.17.0", EPYC), ("3.17.0", EPYC), True, False, False),
    ("mujoco", ("4.0.1", EPYC), ("4.2.0", EPYC), False, True, False),  # another release
    ("mujoco", ("4.2.0", EPYC), ("4.0.1", EPYC), False, True, False),  # older here
    ("mujoco", (None, EPYC), ("4.2.0", EPYC), False, True, False),  # unrecorded release: differs
    ("mujoco", ("4.2.0", EPYC), (None, EPYC), False, True, False),  # MuJoCo not installed here
    ("rigid", ("4.0.1", EPYC), ("4.2.0", EPYC), False, False, False),  # rigid: MuJoCo plays no part
    ("rigid", (None, EPYC), ("4.2.0", EPYC), True, False, False),
    ("rigid", ("4.2.0", EPYC), ("4.2.0", XEON), True, False, True),  # another CPU, capped
    ("rigid", ("4.2.0", EPYC), ("4.2.0", XEON), False, False, False),  # another CPU, converged solves
    ("rigid", ("4.2.0", None), ("4.2.0", EPYC), True, False, True),  # unrecorded CPU: differs
    ("rigid", ("4.2.0", None), ("4.2.0", EPYC), False, False, False),
    ("mujoco", ("4.0.1", XEON), ("4.2.0", EPYC), True, True, True),  # both
    ("mujoco", ("4.0.1", XEON), ("4.2.0", EPYC), False, True, False),
]


@pytest.mark.parametrize(("plant", "made", "here", "capped", "engine", "capped_cpu"), BASIS_CASES)
def test_the_tolerance_is_chosen_by_what_differs(
    plant: str,
    made: tuple[str | None, str | None],
    here: tuple[str | None, str | None],
    capped: bool,
    engine: bool,
    capped_cpu: bool,
) -> None:
    basis = golden_basis(plant, Provenance(*made), Provenance(*here), capped=capped)
    assert basis == GoldenBasis(engine=engine, capped_cpu=capped_cpu)
    # the tolerance of a metric the engine moves by rounding only
    tol = spec("max_abs_interaction_force_error_steady").tolerance_for(basis)
    expected = DEFAULT_TOLERANCE
    if engine or capped_cpu:
        expected = expected.widened(ENGINE_TOLERANCE)
    if capped_cpu:
        expected = expected.widened(CAPPED_CPU_TOLERANCE)
    assert tol == expected
    line = widened_comparison_line(
        "s", plant, Provenance(*made), Provenance(*here), ["mpc"] if capped else []
    )
    assert (line is None) == (basis == STRICT)
    if engine:
        assert line is not None and f"mujoco {here[0] or 'not installed'} installed" in line
        assert (made[0] or "an unrecorded version") in line and "engine tolerance" in line
    if capped_cpu:
        assert line is not None and "mpc (QP solves at the iteration limit)" in line
        assert (made[1] or "an unrecorded CPU") in line and str(here[1]) in line
    if line is not None:
        assert "\n" not in line and line.startswith("s: ")


def test_a_manifest_without_versions_or_cpu_records_nothing() -> None:
    assert Provenance.of_manifest({}) == Provenance()
    assert Provenance.of_manifest({"versions": {"numpy": "2.4.6"}}) == Provenance()
    assert Provenance.of_manifest({"versions": {"mujoco": "not installed"}, "cpu": ""}) == Provenance()
    made = Provenance.of_manifest({"versions": {"mujoco": "4.2.0"}, "cpu": EPYC})
    assert made == Provenance("4.2.0", EPYC)
    for name in ("grip_margin", "paper_nominal_mujoco"):  # a shipped manifest reads without error
        made_with(name)


#: (the run's metrics, the scenario's max_iter) -> capped
CAP_CASES = [
    ({"controller.iterations_max": 200.0}, 200, True),  # results without the count: at the limit
    ({"controller.iterations_max": 199.0}, 200, False),
    ({"controller.iterations_max": 1000.0}, 1000, True),
    ({"controller.iterations_max": 310.0}, 1000, False),
    ({"controller.iterations_max": 200.0}, None, False),  # no limit (not an mpc)
    ({"controller.iterations_max": None}, 200, False),
    ({"controller.iterations_max": math.nan}, 200, False),
    ({}, 200, False),
    ({"controller.iterations_max": 13.0, "controller.iteration_limit": 13.0}, None, True),  # the run's own
    ({"controller.iterations_max": 13.0, "controller.iteration_limit": 50.0}, 13, False),
    ({"controller.iteration_cap_steps": 3.0, "controller.iterations_max": 200.0}, 200, True),  # counted
    ({"controller.iteration_cap_steps": 0.0, "controller.iterations_max": 200.0}, 200, False),
    ({"controller.iteration_cap_steps": 0.0, "controller.iterations_max": 13.0}, 13, False),
]


@pytest.mark.parametrize(("metrics", "limit", "capped"), CAP_CASES)
def test_a_run_is_capped_when_a_solve_stopped_at_the_iteration_limit(
    metrics: dict[str, float | None], limit: int | None, capped: bool
) -> None:
    assert hits_iteration_cap(metrics, limit) is capped


def test_the_iteration_limit_is_read_from_each_mpc() -> None:
    sc = load_scenario(ROOT / "configs" / "mass_error_adaptive.yaml")
    limits = {name: max_iter(sc, name) for name in sc.controllers}
    assert limits["mpc-adaptive"] == 1000 and limits["mpc-adaptive-daqp"] == 1000  # the config's choice
    assert limits["mpc"] == 200 and limits["paper-actual"] is None


@pytest.mark.parametrize(("limit", "capped"), [(7, True), (200, False)])
def test_a_run_at_the_cap_is_found_with_and_without_its_count(limit: int, capped: bool) -> None:
    """A real run: found by its own count, and by the scenario's limit in metrics that lack the count
    and the limit (results written before the run recorded them)."""
    sc = load_scenario(
        ROOT / "configs" / "paper_nominal.yaml", ["duration=0.05", f"controllers.mpc.solver.max_iter={limit}"]
    )
    fresh = dict(run_controller(sc, "mpc").metrics)
    assert is_capped(sc, "mpc", fresh) is capped
    counted = ("controller.iteration_cap_steps", "controller.iteration_limit")
    older = {k: v for k, v in fresh.items() if k not in counted}
    assert is_capped(sc, "mpc", older) is capped
    assert not is_capped(sc, "paper-actual", dict(run_controller(sc, "paper-actual").metrics))


# ---------------------------------------------------------------------------
# The wider tolerances still fail what is beyond them
# ---------------------------------------------------------------------------


def _moved(value: float, tol_rel: float, tol_abs: float, factor: float) -> float:
    return value + factor * max(tol_rel * abs(value), tol_abs)


@pytest.mark.parametrize(
    "basis",
    [GoldenBasis(engine=True), GoldenBasis(capped_cpu=True), GoldenBasis(engine=True, capped_cpu=True)],
    ids=["engine", "capped_cpu", "both"],
)
def test_a_drift_beyond_the_wider_tolerance_still_fails(basis: GoldenBasis) -> None:
    """Every committed metric of grip_margin's MPC, moved by half its widened tolerance, passes;
    moved by twice it, fails alone, naming the metric; the strict comparison fails both."""
    want = {m: v for (c, m), v in committed("grip_margin").items() if c == "mpc"}
    fresh = {k: (math.nan if v is None else v) for k, v in want.items()}
    assert golden_mismatches(want, fresh, basis) == []
    compared = widened = 0
    for key, w in want.items():
        tol = spec(key).tolerance_for(basis)
        if tol is None or w is None:
            continue
        compared += 1
        strict = spec(key).tolerance_for(STRICT)
        assert strict is not None and tol.rel >= strict.rel and tol.absolute >= strict.absolute
        inside = _moved(w, tol.rel, tol.absolute, 0.5)
        outside = _moved(w, tol.rel, tol.absolute, 2.0)
        assert golden_mismatches(want, {**fresh, key: inside}, basis) == [], key
        problems = golden_mismatches(want, {**fresh, key: outside}, basis)
        assert len(problems) == 1 and problems[0].startswith(f"{key}: "), (key, problems)
        assert golden_mismatches(want, {**fresh, key: outside}, STRICT), key
        wide, narrow = (max(t.rel * abs(w), t.absolute) for t in (tol, strict))
        if wide > 2 * narrow:  # widened here: inside the wide tolerance is still a strict mismatch
            assert golden_mismatches(want, {**fresh, key: inside}, STRICT), key
            widened += 1
    assert compared > 50 and widened > 20, (compared, widened)
    assert golden_mismatches(want, {**fresh, "drop_time": math.nan}, basis)  # n/a is not a value
