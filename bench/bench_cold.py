"""Cold-start benchmark: what a newcomer's first run waits for.

Run from the project root: ``.venv/bin/python bench/bench_cold.py`` (``--rounds N``,
``--ref TREE`` to time another checkout's code beside this one, ``--skip-kernels``).

Prints
- whether the first ``plan`` of each studio mission imports numba at all (a small map
  plans in numpy forms: ``planners/jit.py``), and how long it takes;
- a per-kernel table: the compile time of each numba kernel (self time, the kernels it
  compiles inline excluded) on the first ``plan`` of each studio mission with the kernels
  (``jit.use_kernels_for_small_maps(True)``: what the daemon's warm-up compiles, and what a
  map over ``jit.SMALL_MAP_VOXELS`` voxels compiles), in one process with an empty cache;
- the wall time of fresh processes: the first ``missiond plan`` of the studio with an empty
  numba cache (cold), then ``plan``, ``reach``, ``fly`` and ``cmd status`` (of a daemon
  this tree runs beside, and with no daemon to answer) with that cache filled (warm), each
  against ``python -c 'import numpy'`` measured in the same rounds, and against the
  ``--ref`` tree's code when given. Rounds alternate the trees; min and median.

Every cold run gets its own fresh ``NUMBA_CACHE_DIR``; nothing is read from ``~/.cache``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
MISSIONS = ("studio-raycast", "studio-relaxation", "studio-two-contacts")
CLI = "import sys; from missiond.cli import main; sys.exit(main(sys.argv[1:]))"


# ------------------------------------------------------------------ compile time per kernel


def kernel_table(missions: list[str]) -> None:
    """Child process: plan each mission in the small-map forms, then with the kernels and an
    empty cache, timing each kernel's compile."""
    from missiond.mission import load_mission, plan_mission
    from planners import jit

    for name in missions:
        t0 = time.perf_counter()
        result = plan_mission(load_mission(str(ROOT / "configs" / f"{name}.yaml")))
        print(f"  {name}: {result.status.value} in {time.perf_counter() - t0:.2f} s "
              f"(small-map forms; numba imported: {'numba' in sys.modules})", flush=True)
    jit.use_kernels_for_small_maps(True)
    from numba.core import dispatcher

    spent: dict[str, list[float]] = {}  # kernel -> [self s, inclusive s, signatures]
    stack: list[float] = []  # inclusive time of the kernels compiled inside the current one
    names: list[str] = []  # the kernels being compiled, outermost first
    callers: dict[str, set[str]] = {}  # numba's own helpers -> the planner kernels using them
    original = dispatcher.Dispatcher.compile

    def timed_compile(self: Any, sig: Any) -> Any:
        # CPU time of this thread: compiling is single-threaded, and other processes on a
        # shared machine then change the figures less than they change wall time
        t0 = time.thread_time()
        name = f"{self.py_func.__module__}.{self.py_func.__qualname__}"
        if not name.startswith(("planners", "hal")):
            name = "numba." + self.py_func.__qualname__.split(".")[0]
            planner_callers = [n for n in names if not n.startswith("numba.")]
            if planner_callers:
                callers.setdefault(name, set()).add(planner_callers[-1].rsplit(".", 1)[-1])
        names.append(name)
        stack.append(0.0)
        try:
            return original(self, sig)
        finally:
            names.pop()
            inner = stack.pop()
            took = time.thread_time() - t0
            if stack:
                stack[-1] += took
            rec = spent.setdefault(name, [0.0, 0.0, 0.0])
            rec[0] += took - inner
            rec[1] += took
            rec[2] += 1

    dispatcher.Dispatcher.compile = timed_compile  # type: ignore[method-assign, assignment]
    for name in missions:
        t0 = time.perf_counter()
        result = plan_mission(load_mission(str(ROOT / "configs" / f"{name}.yaml")))
        print(f"  {name}: {result.status.value} in {time.perf_counter() - t0:.2f} s "
              "(kernels, first plan with them in this process)", flush=True)
    total = sum(r[0] for r in spent.values())
    print(f"\n  {'kernel (CPU s of compiling)':<44} {'calls':>5} {'self s':>7} {'incl s':>7}")
    for name, (self_s, incl_s, sigs) in sorted(spent.items(), key=lambda kv: -kv[1][0]):
        if self_s < 0.05:
            continue
        used_by = ",".join(sorted(callers.get(name, ())))
        print(f"  {name[:44]:<44} {int(sigs):>5} {self_s:>7.2f} {incl_s:>7.2f}  {used_by[:60]}")
    print(f"  {'total (' + str(len(spent)) + ' kernels)':<44} {'':>5} {total:>7.2f}")


# ------------------------------------------------------------------ fresh-process wall times


def run_s(tree: Path, args: list[str], cache: str, code: str = CLI) -> float:
    env = dict(os.environ, PYTHONPATH=str(tree), NUMBA_CACHE_DIR=cache)
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", code, *args], cwd=tree, env=env,
                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    took = time.perf_counter() - t0
    # 3: `cmd status` with no daemon to answer (the process start is what is timed)
    if proc.returncode not in (0, 1, 3) or "internal error" in proc.stderr:
        raise RuntimeError(f"{tree}: {' '.join(args)} exited {proc.returncode}: {proc.stderr}")
    return took


DAEMON_ENDPOINT = "tcp/127.0.0.1:17461"


def commands(out_dir: str) -> dict[str, list[str]]:
    mission = "configs/studio-raycast.yaml"
    return {
        "plan": ["plan", mission, "-o", os.path.join(out_dir, "p.csv")],
        "plan contact": ["plan", "configs/studio-relaxation.yaml"],
        "reach": ["reach", mission, "--json"],
        "fly": ["fly", mission],
        "fly contact": ["fly"],
        "cmd status": ["cmd", "--connect", DAEMON_ENDPOINT, "status"],
        "cmd status, no daemon": ["cmd", "--connect", "tcp/127.0.0.1:17462", "--timeout", "0.2",
                                  "status"],
        "--help": ["--help"],
    }


def start_daemon(state_dir: str) -> subprocess.Popen[bytes]:
    """This tree's daemon on the studio, for ``cmd status`` to ask (it answers at once)."""
    proc = subprocess.Popen(
        [sys.executable, "-c", CLI, "run", "--state-dir", state_dir, "--listen",
         DAEMON_ENDPOINT], cwd=ROOT, env=dict(os.environ, PYTHONPATH=str(ROOT)),
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        probe = subprocess.run([sys.executable, "-c", CLI, "cmd", "--connect", DAEMON_ENDPOINT,
                                "--timeout", "1", "status"], cwd=ROOT, capture_output=True,
                               env=dict(os.environ, PYTHONPATH=str(ROOT)))
        if probe.returncode == 0:
            return proc
        time.sleep(0.5)
    proc.kill()
    raise RuntimeError("the daemon for `cmd status` did not answer within 60 s")


def wall_times(trees: dict[str, Path], rounds: int) -> None:
    times: dict[tuple[str, str], list[float]] = {}
    tmp = tempfile.mkdtemp(prefix="bench-cold-")
    daemon = start_daemon(os.path.join(tmp, "daemon-state"))
    try:
        for r in range(rounds):
            for label, tree in (trees.items() if r % 2 == 0 else reversed(trees.items())):
                cache = tempfile.mkdtemp(dir=tmp)
                cmds = commands(tmp)
                times.setdefault(("python -c 'import numpy'", label), []).append(
                    run_s(tree, [], cache, "import numpy"))
                times.setdefault(("cold plan (empty cache)", label), []).append(
                    run_s(tree, cmds["plan"], cache))
                times.setdefault(("cold plan contact (after plan)", label), []).append(
                    run_s(tree, cmds["plan contact"], cache))
                for what, args in cmds.items():  # the first run compiles what plan did not
                    first = run_s(tree, args, cache)
                    if what not in ("plan", "plan contact"):
                        times.setdefault((f"first {what} (after plans)", label), []).append(first)
                    times.setdefault((f"warm {what}", label), []).append(
                        run_s(tree, args, cache))
                shutil.rmtree(cache, ignore_errors=True)
            print(f"  round {r + 1}/{rounds} done", flush=True)
    finally:
        daemon.terminate()
        daemon.wait(timeout=60)
        shutil.rmtree(tmp, ignore_errors=True)
    labels = list(trees)
    ref = labels[-1]
    print(f"\n  {'fresh process':<34}" + "".join(f" {lab + ' min/med s':>22}" for lab in labels)
          + (f" {'ratio med':>10}" if len(labels) > 1 else "") + f" {'x numpy':>8}")
    for what in dict.fromkeys(w for w, _ in times):
        cells = []
        for lab in labels:
            ts = times[(what, lab)]
            cells.append(f"{min(ts):>10.2f} / {statistics.median(ts):<10.2f}")
        line = f"  {what:<34}" + "".join(f" {c:>22}" for c in cells)
        med = {lab: statistics.median(times[(what, lab)]) for lab in labels}
        if len(labels) > 1:
            line += f" {med[labels[0]] / med[ref]:>10.2f}"
        numpy_s = statistics.median(times[("python -c 'import numpy'", labels[0])])
        line += f" {med[labels[0]] / numpy_s:>8.1f}"
        print(line)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--ref", type=Path, help="another checkout (e.g. the previous main)")
    ap.add_argument("--skip-kernels", action="store_true")
    ap.add_argument("--skip-walls", action="store_true")
    ap.add_argument("--kernels-child", nargs="*", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.kernels_child is not None:
        kernel_table(args.kernels_child or list(MISSIONS))
        return 0
    trees = {"this": ROOT}
    if args.ref:
        trees["ref"] = args.ref.resolve()
    if not args.skip_kernels:
        for label, tree in trees.items():
            print(f"compile time per kernel, {label} ({tree}), empty cache:", flush=True)
            with tempfile.TemporaryDirectory() as cache:
                env = dict(os.environ, PYTHONPATH=str(tree), NUMBA_CACHE_DIR=cache)
                subprocess.run([sys.executable, str(ROOT / "bench" / "bench_cold.py"),
                                "--kernels-child", *MISSIONS], cwd=tree, env=env, check=True)
    if not args.skip_walls:
        print(f"\nfresh-process wall times, {args.rounds} rounds:", flush=True)
        wall_times(trees, args.rounds)
    return 0


if __name__ == "__main__":
    sys.exit(main())
