"""Load a shipped scenario and run it from Python (what ``mpc-push run`` does).

    python examples/run_scenario.py                                   # paper_initial_error, 1 s
    python examples/run_scenario.py configs/paper_nominal.yaml --set duration=2.0
    python examples/run_scenario.py --out /tmp/runs                   # also write the run folders

Every controller of the scenario runs on the scenario's truth plant under
identical conditions (same seed, noise, disturbances and start).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from mpc_push.config.scenario import load_scenario
from mpc_push.experiments.runner import run_controller, write_run

ROOT = Path(__file__).resolve().parents[1]

#: (metric key, label) printed per controller.
SHOWN = (
    ("max_abs_position_error", "max |e_x| [m]"),
    ("max_abs_interaction_force_error_steady", "max |e_I| after transient [N]"),
    ("separation_time", "separation [s]"),
    ("max_pull_demand", "max pull demand [N]"),
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", type=Path, default=ROOT / "configs" / "paper_initial_error.yaml")
    ap.add_argument(
        "--set", dest="overrides", action="append", default=None, help="key.path=value (default duration=1.0)"
    )
    ap.add_argument("--out", type=Path, help="write <out>/<scenario>/<controller>/ like mpc-push run")
    args = ap.parse_args()

    # The same strict parsing and file:line errors as the CLI (a ConfigError).
    scenario = load_scenario(args.scenario, overrides=args.overrides or ["duration=1.0"])
    print(f"scenario: {scenario.name} ({scenario.duration:g} s, plant {scenario.plant.type})")
    print(f"{'controller':<16}" + "".join(f"{label:>32}" for _, label in SHOWN))
    for name in scenario.controller_names:
        result = run_controller(scenario, name)
        if result.log.failure:
            print(f"{name:<16} failed: {result.log.failure}")
            continue
        print(f"{name:<16}" + "".join(f"{result.metrics[key]:>32.4g}" for key, _ in SHOWN))
        if args.out is not None:
            print(f"  wrote {write_run(result, args.out)}")


if __name__ == "__main__":
    main()
