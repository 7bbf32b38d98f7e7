r"""How far every metric of the MuJoCo scenarios moves between MuJoCo releases.  A script.

    python benchmarks/engine_drift.py --python VENV_A --python VENV_B ... [--out results/bench]
        [--only-shipped] [--repeat]
    python benchmarks/engine_drift.py --from results/bench/engine_drift.json

Each ``--python`` is an interpreter (a venv's ``bin/python``, or the venv's
folder) with one MuJoCo release and this checkout's dependencies; the script
puts this checkout first on its ``PYTHONPATH``, so each measures the same
code.  Without ``--python`` only the running interpreter is measured.  In
each interpreter, in a fresh process with one BLAS thread (as the CLI), the
script runs every controller of every case and keeps every metric the report
has (``augment_metrics``: what ``metrics.csv`` holds); timing metrics are left
out (they measure the computer).  ``--repeat`` runs the first interpreter a
second time and records how many values differ (bit for bit).  ``--from``
analyses the runs an ``engine_drift.json`` holds again, without simulating
(after a change of the registry's tolerances or of the committed results).

``results/bench/engine_drift.json`` and ``.md`` were made with three venvs
that differ only in MuJoCo (every other package from
``requirements-lock.txt``), one at a time on a 2-core machine (about 75 s of
CPU per release)::

    grep -v -i '^mujoco' requirements-lock.txt > /tmp/lock-no-mujoco.txt
    for v in 4.0.1 4.1.0 4.2.0; do
        python3 -m venv /tmp/venv-mj$v
        /tmp/venv-mj$v/bin/pip install -c /tmp/lock-no-mujoco.txt -e ".[test,mujoco]" mujoco==$v
    done
    python benchmarks/engine_drift.py --python /tmp/venv-mj4.0.1 --python /tmp/venv-mj4.1.0 \
        --python /tmp/venv-mj4.2.0 --repeat

The cases are the shipped MuJoCo configs (:data:`CONFIGS`) as shipped and
:data:`DRAWN_PER_CONFIG` variants of each drawn from wide ranges
(:func:`drawn_variants`: friction, masses, a model mass error, squeeze
schedules, forces, trajectories, initial errors, horizons, sensor noise), so
a tolerance derived from the result is not fitted to the shipped values only.

Written to ``--out``: ``engine_drift.json`` (every value under every
release; per metric the largest differences, :func:`compare`; per pair of
releases a summary; the committed values of ``results/<scenario>/metrics.csv``
each release does not reproduce at the strict registry tolerance,
:func:`committed_check`; and the pairs the registry's engine tolerance does
not cover, :func:`uncovered`) and ``engine_drift.md`` (the tables).  A value
that is n/a under one release and a number under another is counted in
``na_mismatch``.  The registry (``MetricSpec.engine_tolerance`` in
``mpc_push/metrics/registry.py``) derives its engine tolerances from this
measurement; ``tests/test_metrics.py`` checks them against the stored runs.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import json
import math
import os
import random
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

#: The shipped MuJoCo configs.
CONFIGS: tuple[str, ...] = ("configs/grip_margin.yaml", "configs/paper_nominal_mujoco.yaml")

#: Variants drawn per config (:func:`drawn_variants`), and the seed of the draw.
DRAWN_PER_CONFIG = 12
DRAW_SEED = 20261

Case = tuple[str, str, tuple[str, ...]]


def _grip_margin_variant(rng: random.Random) -> tuple[str, ...]:
    """The held object under other friction, mass, squeeze schedule, noise, horizon, initial error."""
    mo = rng.uniform(0.40, 0.60)
    f_hold = rng.uniform(6.5, 9.0)
    f_end = rng.uniform(2.0, 3.5)
    t_ramp = rng.uniform(1.2, 1.8)
    out = [
        f"grip.mu={rng.uniform(0.42, 0.60):.3g}",
        f"plant.params.mo={mo:.3g}",
        f"model.params.mo={mo * rng.uniform(0.95, 1.05):.3g}",
        f"task.schedule=[[0.0, {f_hold:.3g}], [{t_ramp:.3g}, {f_hold:.3g}], [4.0, {f_end:.3g}]]",
        f"controllers.mpc.horizon={rng.randint(12, 30)}",
        f"initial.velocity_error={rng.uniform(-0.04, 0.04):.3g}",
    ]
    if rng.random() < 0.5:
        out += [f"seed={rng.randint(1, 999)}", f"sensors.position_noise={rng.uniform(5e-7, 5e-6):.3g}"]
    return tuple(out)


def _paper_nominal_mujoco_variant(rng: random.Random) -> tuple[str, ...]:
    """The sliding object under other forces, trajectories, initial errors, plant mass, noise."""
    out = [
        f"task.interaction_force={rng.uniform(3.0, 8.0):.3g}",
        f"task.trajectory.amplitude={rng.uniform(0.5, 1.2):.3g}",
        f"task.trajectory.frequency={rng.uniform(0.3, 0.9):.3g}",
        f"initial.position_error={rng.uniform(-0.02, 0.02):.3g}",
        f"initial.velocity_error={rng.uniform(-0.05, 0.05):.3g}",
        f"plant.params.mo={rng.uniform(0.85, 1.15):.3g}",  # the model keeps 1.0 kg: a mass error
        f"duration={rng.uniform(2.5, 4.0):.3g}",
    ]
    if rng.random() < 0.5:
        out += [
            f"seed={rng.randint(1, 999)}",
            f"sensors.position_noise={rng.uniform(5e-7, 3e-6):.3g}",
            f"sensors.velocity_noise={rng.uniform(5e-6, 3e-5):.3g}",
        ]
    return tuple(out)


def drawn_variants(per_config: int = DRAWN_PER_CONFIG, seed: int = DRAW_SEED) -> tuple[Case, ...]:
    """``(case name, config, --set overrides)``: each shipped config as shipped, then ``per_config``
    variants drawn from wide ranges (values nobody chose, fixed by ``seed``)."""
    rng = random.Random(seed)
    cases: list[Case] = []
    for config, draw in zip(CONFIGS, (_grip_margin_variant, _paper_nominal_mujoco_variant), strict=True):
        name = Path(config).stem
        cases.append((name, config, ()))
        cases += [(f"{name}/v{i + 1:02d}", config, draw(rng)) for i in range(per_config)]
    return tuple(cases)


# ---------------------------------------------------------------------------
# The worker: runs in each interpreter
# ---------------------------------------------------------------------------


def worker(cases: list[Case]) -> dict[str, Any]:
    """Every non-timing metric of every controller of every case, in this interpreter."""
    from mpc_push.config.scenario import load_scenario
    from mpc_push.experiments.outputs import cpu_model, package_versions
    from mpc_push.experiments.runner import run_controller
    from mpc_push.metrics.registry import spec
    from mpc_push.reporting.compare import augment_metrics

    out: dict[str, Any] = {"versions": package_versions(), "cpu": cpu_model(), "cases": {}}
    t0 = time.process_time()
    for case, config, overrides in cases:
        sc = load_scenario(ROOT / config, overrides)
        runs: dict[str, dict[str, float | None]] = {}
        for name in sc.controllers:
            metrics = augment_metrics(run_controller(sc, name))
            runs[name] = {
                k: (v if math.isfinite(v) else None) for k, v in metrics.items() if not spec(k).timing
            }
        out["cases"][case] = {"config": config, "overrides": list(overrides), "controllers": runs}
    out["cpu_s"] = time.process_time() - t0
    return out


def run_in(python: str, cases: list[Case]) -> dict[str, Any]:
    """:func:`worker` in a fresh process of ``python`` (one BLAS thread, as the CLI)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        env[name] = "1"
    proc = subprocess.run(
        [python, str(Path(__file__).resolve()), "--worker"],
        input=json.dumps(cases),
        capture_output=True,
        text=True,
        env=env,
        check=False,
    )
    if proc.returncode != 0:
        raise SystemExit(f"{python}: the worker failed:\n{proc.stderr}")
    result: dict[str, Any] = json.loads(proc.stdout)
    return result


# ---------------------------------------------------------------------------
# The comparison
# ---------------------------------------------------------------------------

Pair = tuple[str, str, str, str, "float | None", str, "float | None"]


def _label(run: dict[str, Any]) -> str:
    return str(run["versions"].get("mujoco", "?"))


def release_pairs(runs: list[dict[str, Any]]) -> Iterator[Pair]:
    """``(metric, case, controller, release a, a, release b, b)`` for every value, every pair of releases."""
    for case in runs[0]["cases"]:
        for ctrl in runs[0]["cases"][case]["controllers"]:
            tables = [r["cases"][case]["controllers"][ctrl] for r in runs]
            for key in sorted(set().union(*tables)):
                for ra, rb in itertools.combinations(range(len(runs)), 2):
                    a, b = tables[ra].get(key), tables[rb].get(key)
                    yield key, case, ctrl, _label(runs[ra]), a, _label(runs[rb]), b


def committed_values(case: str) -> dict[tuple[str, str], float | None] | None:
    """``(controller, metric) -> value`` of ``results/<case>/metrics.csv`` (non-timing); ``None``
    when it does not exist (a drawn variant, or not committed)."""
    from mpc_push.metrics.registry import spec

    path = ROOT / "results" / case / "metrics.csv"
    if "/" in case or not path.exists():
        return None
    with path.open() as fh:
        return {
            (r["controller"], r["metric"]): float(r["value"]) if r["value"] else None
            for r in csv.DictReader(fh)
            if not spec(r["metric"]).timing
        }


def committed_pairs(runs: list[dict[str, Any]]) -> Iterator[Pair]:
    """``(metric, case, controller, "committed", w, release, g)`` for every committed value of a
    shipped case and every release."""
    for case in runs[0]["cases"]:
        want = committed_values(case)
        if want is None:
            continue
        for (ctrl, key), w in sorted(want.items()):
            for run in runs:
                yield (
                    key,
                    case,
                    ctrl,
                    "committed",
                    w,
                    _label(run),
                    run["cases"][case]["controllers"][ctrl].get(key),
                )


def _strict_absolute(key: str) -> float:
    from mpc_push.metrics.registry import spec

    return spec(key).tolerance.absolute


def compare(runs: list[dict[str, Any]]) -> tuple[dict[str, dict[str, Any]], dict[str, dict[str, Any]]]:
    """Per metric and per pair of releases: the largest differences over all cases and controllers.

    Per metric: ``needed_rel``, the largest ``|a - b| / min(|a|, |b|)`` over the pairs whose
    difference exceeds the metric's strict absolute tolerance (either value may be the committed
    one: the rule ``|g - w| <= rel |w|`` must hold both ways), overall and per config; ``zero_abs``,
    the largest such difference where one value is 0 (only an absolute tolerance covers it).
    """
    per: dict[str, dict[str, Any]] = {}
    pairs: dict[str, dict[str, Any]] = {}
    seen: set[tuple[str, str, str]] = set()
    for key, case, ctrl, la, a, lb, b in release_pairs(runs):
        e = per.setdefault(
            key,
            {
                "values": 0,
                "differing": 0,
                "na_mismatch": 0,
                "max_abs": 0.0,
                "needed_rel": 0.0,
                "zero_abs": 0.0,
                "by_config": {},
                "worst": None,
            },
        )
        if (key, case, ctrl) not in seen:
            seen.add((key, case, ctrl))
            e["values"] += 1
            vals = [r["cases"][case]["controllers"][ctrl].get(key) for r in runs]
            if len({json.dumps(v) for v in vals}) > 1:
                e["differing"] += 1
            if any(v is None for v in vals) and not all(v is None for v in vals):
                e["na_mismatch"] += 1
        c = e["by_config"].setdefault(case.split("/", 1)[0], {"needed_rel": 0.0, "zero_abs": 0.0})
        p = pairs.setdefault(
            f"{la} vs {lb}", {"values": 0, "differing": 0, "beyond_strict": 0, "na_mismatch": 0}
        )
        p["values"] += 1
        if a is None or b is None:
            if (a is None) != (b is None):
                p["differing"] += 1
                p["na_mismatch"] += 1
                p["beyond_strict"] += 1
            continue
        d, floor = abs(a - b), _strict_absolute(key)
        if d > 0:
            p["differing"] += 1
        if d > max(1e-6 * min(abs(a), abs(b)), floor):
            p["beyond_strict"] += 1
        e["max_abs"] = max(e["max_abs"], d)
        if d <= floor:
            continue
        small = min(abs(a), abs(b))
        field, amount = ("needed_rel", d / small) if small > 0 else ("zero_abs", d)
        c[field] = max(c[field], amount)
        if amount > e[field]:
            e[field] = amount
            if field == "needed_rel" or e["needed_rel"] == 0.0:
                e["worst"] = {"case": case, "controller": ctrl, "values": {la: a, lb: b}}
    return per, pairs


def uncovered(runs: list[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    """Per metric: the pairs (of releases, and committed against each release) that the registry's
    engine tolerance does not cover with either value as the committed one."""
    from mpc_push.metrics.registry import GoldenBasis, spec

    engine = GoldenBasis(engine=True)
    out: dict[str, list[dict[str, Any]]] = {}
    for key, case, ctrl, la, a, lb, b in itertools.chain(release_pairs(runs), committed_pairs(runs)):
        tol = spec(key).tolerance_for(engine)
        if tol is not None and not (tol.accepts(a, b) and tol.accepts(b, a)):
            out.setdefault(key, []).append({"case": case, "controller": ctrl, "values": {la: a, lb: b}})
    return out


def committed_check(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """For each shipped case: per release, how many committed values it reproduces at the strict
    registry tolerance; and every value some release does not reproduce, under every release."""
    from mpc_push.metrics.registry import spec

    out: dict[str, Any] = {}
    for case in runs[0]["cases"]:
        want = committed_values(case)
        if want is None:
            continue
        per_release: dict[str, int] = {}
        off: dict[str, dict[str, float | None]] = {}
        for (ctrl, key), w in sorted(want.items()):
            tol = spec(key).tolerance
            for run in runs:
                g = run["cases"][case]["controllers"][ctrl].get(key)
                if not tol.accepts(w, g):
                    per_release[_label(run)] = per_release.get(_label(run), 0) + 1
                    off[f"{ctrl}/{key}"] = {"committed": w} | {
                        _label(r): r["cases"][case]["controllers"][ctrl].get(key) for r in runs
                    }
        out[case] = {
            "compared": len(want),
            "not_reproduced": {_label(r): per_release.get(_label(r), 0) for r in runs},
            "values": off,
        }
    return out


def identical(a: dict[str, Any], b: dict[str, Any]) -> int:
    """How many values differ (bit for bit) between two runs of the same cases."""
    n = 0
    for case, data in a["cases"].items():
        for ctrl, table in data["controllers"].items():
            other = b["cases"][case]["controllers"][ctrl]
            n += sum(json.dumps(table.get(k)) != json.dumps(other.get(k)) for k in set(table) | set(other))
    return n


# ---------------------------------------------------------------------------
# The report
# ---------------------------------------------------------------------------


def _num(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.10g}"


def markdown(doc: dict[str, Any]) -> str:
    from mpc_push.metrics.registry import spec

    runs, per, pairs = doc["runs"], doc["metrics"], doc["pairs"]
    configs = [Path(c).stem for c in CONFIGS]
    labels = doc["mujoco"]
    v = runs[0]["versions"]
    n_cases = len(runs[0]["cases"])
    n_values = sum(len(t) for c in runs[0]["cases"].values() for t in c["controllers"].values())
    lines = [
        "# MuJoCo engine drift",
        "",
        "Made by `benchmarks/engine_drift.py` (its docstring has the command and how the venvs were made):",
        "",
        f"    {doc['command']}",
        "",
        f"MuJoCo {', '.join(labels)}; every other package the same (numpy {v.get('numpy')}, "
        f"scipy {v.get('scipy')}, osqp {v.get('osqp')}, daqp {v.get('daqp')}, Python {v.get('python')}), "
        f"CPU {runs[0].get('cpu')}, one BLAS thread. {n_cases} cases: the shipped MuJoCo configs "
        f"and {doc['drawn_per_config']} variants of each drawn from wide ranges (listed at the end), "
        f"every controller, every non-timing metric: {n_values} values per release.",
        "",
    ]
    if "repeat_differing" in doc:
        lines += [
            f"Same build twice (MuJoCo {labels[0]}, two fresh processes): "
            f"{doc['repeat_differing']} of {n_values} values differ"
            + (" (bit-identical)." if doc["repeat_differing"] == 0 else "."),
            "",
        ]
    lines += [
        "## Per pair of releases",
        "",
        "`beyond strict`: values outside the strict registry tolerance (rel 1e-6 / the metric's absolute).",
        "",
        "| releases | values | differing | beyond strict | n/a mismatch |",
        "|---|---:|---:|---:|---:|",
    ]
    for name, p in pairs.items():
        lines.append(
            f"| {name} | {p['values']} | {p['differing']} | {p['beyond_strict']} | {p['na_mismatch']} |"
        )
    lines += [
        "",
        "## Per metric",
        "",
        "Over all cases, controllers and pairs of releases `a`, `b` whose difference exceeds the "
        "metric's strict absolute tolerance: `max abs`, the largest `|a - b|`; `needed rel`, the "
        "largest `|a - b| / min(|a|, |b|)` (what the `rel` of a tolerance `max(rel |w|, abs)` must be "
        "for either value to reproduce the other), overall and per config; `zero abs`, the largest "
        "difference where one value is 0 (only an absolute tolerance covers it). `engine tolerance`: "
        "the registry's (`MetricSpec.engine_tolerance` in mpc_push/metrics/registry.py, chaotic "
        "metrics there with the reason); `uncovered`: pairs it does not cover, counting the committed "
        "values against each release too. Metrics that never differ are listed after the table.",
        "",
        "| metric | values | differing | max abs | needed rel | "
        + " | ".join(configs)
        + " | zero abs | engine tolerance | uncovered | worst case |",
        "|---|---:|---:|---:|---:|" + "---:|" * len(configs) + "---:|---|---:|---|",
    ]
    missed = doc["uncovered"]
    same = []
    for key, e in sorted(per.items(), key=lambda kv: (-kv[1]["needed_rel"], -kv[1]["zero_abs"], kv[0])):
        if e["differing"] == 0 and key not in missed:
            same.append(key)
            continue
        w = e["worst"]
        where = ""
        if w is not None:
            shown = ", ".join(f"{k}: {_num(x)}" for k, x in w["values"].items())
            where = f"{w['case']} / {w['controller']} ({shown})"
        by = " | ".join(f"{e['by_config'].get(c, {}).get('needed_rel', 0.0):.3g}" for c in configs)
        lines.append(
            f"| {key} | {e['values']} | {e['differing']} | {e['max_abs']:.3g} | {e['needed_rel']:.3g} | "
            f"{by} | {e['zero_abs']:.3g} | {spec(key).engine_tolerance} | {len(missed.get(key, []))} | "
            f"{where} |"
        )
    lines += ["", f"Identical under every release: {', '.join(same) if same else 'none'}.", ""]
    lines += [
        "## The committed results",
        "",
        "Values of `results/<scenario>/metrics.csv` (non-timing, made with the MuJoCo release its "
        "manifest records, or an unrecorded one) that each release does not reproduce at the strict "
        "registry tolerance.",
        "",
        "| scenario | compared | " + " | ".join(f"not reproduced by {x}" for x in labels) + " |",
        "|---|---:|" + "---:|" * len(labels),
    ]
    for case, c in doc["committed"].items():
        counts = " | ".join(str(c["not_reproduced"].get(x, 0)) for x in labels)
        lines.append(f"| {case} | {c['compared']} | {counts} |")
    lines += ["", "| scenario | controller / metric | committed | " + " | ".join(labels) + " |"]
    lines.append("|---|---|---:|" + "---:|" * len(labels))
    for case, c in doc["committed"].items():
        for name, vals in c["values"].items():
            shown = " | ".join(_num(vals.get(x)) for x in labels)
            lines.append(f"| {case} | {name} | {_num(vals['committed'])} | {shown} |")
    lines += ["", "## The cases", "", "| case | config | --set |", "|---|---|---|"]
    for case, data in runs[0]["cases"].items():
        sets = " ".join(f"`{o}`" for o in data["overrides"]) or "(as shipped)"
        lines.append(f"| {case} | {data['config']} | {sets} |")
    return "\n".join(lines) + "\n"


def analyse(doc: dict[str, Any]) -> dict[str, Any]:
    """``doc`` with the comparisons of its runs (re)computed."""
    doc["metrics"], doc["pairs"] = compare(doc["runs"])
    doc["committed"] = committed_check(doc["runs"])
    doc["uncovered"] = uncovered(doc["runs"])
    return doc


def measure(args: argparse.Namespace) -> dict[str, Any]:
    """Run every case in every interpreter; the document ``engine_drift.json`` holds."""
    cases = [c for c in drawn_variants() if not args.only_shipped or not c[2]]
    pythons = []
    for p in args.python or [sys.executable]:
        path = Path(p)
        pythons.append(str(path / "bin" / "python") if path.is_dir() else p)
    runs = []
    for py in pythons:
        print(f"running {len(cases)} cases in {py} ...", file=sys.stderr, flush=True)
        runs.append(run_in(py, cases))
        done = runs[-1]
        print(f"  mujoco {done['versions'].get('mujoco')}: {done['cpu_s']:.1f} s CPU", file=sys.stderr)
    labels = [_label(r) for r in runs]
    # the command without this machine's paths: each interpreter named by its MuJoCo release
    command = "python benchmarks/engine_drift.py " + " ".join(f"--python <venv: mujoco {v}>" for v in labels)
    command += (" --only-shipped" if args.only_shipped else "") + (" --repeat" if args.repeat else "")
    doc: dict[str, Any] = {
        "command": command,
        "drawn_per_config": 0 if args.only_shipped else DRAWN_PER_CONFIG,
        "draw_seed": DRAW_SEED,
        "mujoco": labels,
        "runs": runs,
    }
    if args.repeat:
        print(f"running {len(cases)} cases in {pythons[0]} again ...", file=sys.stderr, flush=True)
        doc["repeat_differing"] = identical(runs[0], run_in(pythons[0], cases))
    return doc


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--python", action="append", default=[], help="an interpreter or venv (repeatable)")
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "bench")
    ap.add_argument("--only-shipped", action="store_true", help="the shipped configs only, no variants")
    ap.add_argument("--repeat", action="store_true", help="run the first interpreter twice: same bits?")
    ap.add_argument(
        "--from",
        dest="source",
        type=Path,
        help="analyse the runs of an engine_drift.json again (no simulation; --python etc. ignored)",
    )
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        cases = [(c, f, tuple(o)) for c, f, o in json.loads(sys.stdin.read())]
        print(json.dumps(worker(cases)))
        return 0
    doc = analyse(json.loads(args.source.read_text()) if args.source is not None else measure(args))
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "engine_drift.json").write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")
    (args.out / "engine_drift.md").write_text(markdown(doc))
    print(f"wrote {args.out / 'engine_drift.json'} and engine_drift.md", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
