"""Run a scenario file from Python, save its figures and an animated GIF.

    python examples/animate_mission.py [examples/mission.toml] [--out out/animate]

The same as ``mrs-convex simulate SCENARIO --out DIR --animate``, written with the
library's API so it can be adapted: load and validate the scenario, run it (a mission,
or a single stage), draw every figure, then the GIF.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from mrs_convex import load_scenario, plotting, run_scenario

HERE = Path(__file__).resolve().parent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default=str(HERE / "mission.toml"))
    parser.add_argument("--out", default="out/animate", help="output directory")
    parser.add_argument("--safety", choices=["on", "off"], default=None)
    parser.add_argument("--frames", type=int, default=160, help="most frames in the GIF")
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")

    scenario = load_scenario(args.scenario)  # raises ScenarioError naming the bad key
    safety = None if args.safety is None else args.safety == "on"
    run = run_scenario(scenario, safety=safety, progress=lambda text: print("...", text))
    print(f"{scenario.name}: success={run.success}, failure={run.failure}")

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for stem, fig in plotting.run_figures(run).items():
        print("wrote", plotting.save_figure(fig, out / f"{stem}.png"))
    gif = plotting.animate_run(run, out / "animation.gif", max_frames=args.frames, fps=12)
    print("wrote", gif)


if __name__ == "__main__":
    main()
