"""Regenerate the README's pictures: ``python docs/make_images.py [--out docs/img]``.

For each bundled studio mission (``configs/studio-*.yaml``, the reference paper's three
experiment sets) it runs the real commands in-process, the way an operator would::

    missiond plan  configs/studio-X.yaml -o WORK/X.csv            (X.json beside it)
    missiond fly   configs/studio-X.yaml --plan WORK/X.json --log WORK/run-X.csv
    missiond plot  plan WORK/X.json --mission configs/studio-X.yaml -o OUT/plan-studio-X.png
    missiond plot  run  WORK/run-X.csv --plan WORK/X.json --mission ... -o OUT/run-studio-X.png

and once for the map ``missiond plot reach configs/studio-raycast.yaml -o OUT/reach-studio.png``.
Everything is seeded (the missions' planner seeds, fly's world seed 0), so the pictures only
change when the planners, the executor or the plots do.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
MISSIONS = ("raycast", "relaxation", "two-contacts")
REACH_HEIGHTS = "0.5,1.5"


def _missiond(*argv: str) -> None:
    from missiond.cli import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        status = main(list(argv))
    if status != 0:
        raise RuntimeError(f"missiond {' '.join(argv)} exited with {status}:\n{out.getvalue()}")


def make_images(out_dir: Path, configs: Path = REPO / "configs",
                missions: tuple[str, ...] = MISSIONS) -> list[Path]:
    """Write the pictures into ``out_dir``; returns their paths."""
    from missiond.progress import track

    out_dir.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    with tempfile.TemporaryDirectory(prefix="missiond-docs-") as tmp:
        work = Path(tmp)
        for name in track(missions, "plan, fly and plot the studio missions"):
            mission = str(configs / f"studio-{name}.yaml")
            plan_csv = work / f"{name}.csv"
            plan_json = work / f"{name}.json"
            run_csv = work / f"run-{name}.csv"
            _missiond("plan", mission, "-o", str(plan_csv))
            _missiond("fly", mission, "--plan", str(plan_json), "--log", str(run_csv))
            plan_png = out_dir / f"plan-studio-{name}.png"
            run_png = out_dir / f"run-studio-{name}.png"
            _missiond("plot", "plan", str(plan_json), "--mission", mission, "-o", str(plan_png))
            _missiond("plot", "run", str(run_csv), "--plan", str(plan_json), "--mission",
                      mission, "--title", f"studio-{name}: planned vs flown (simulated, seed 0)",
                      "-o", str(run_png))
            written += [plan_png, run_png]
    reach_png = out_dir / "reach-studio.png"
    _missiond("plot", "reach", str(configs / "studio-raycast.yaml"), "--heights", REACH_HEIGHTS,
              "-o", str(reach_png))
    written.append(reach_png)
    return written


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default=str(REPO / "docs" / "img"), help="output directory")
    args = p.parse_args(argv)
    for path in make_images(Path(args.out)):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
