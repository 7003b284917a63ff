"""A fresh process plans, checks the reach of and flies the bundled studio without numba
(``planners/jit.py``: a small map's numpy forms): the first run on a fresh install is as
quick as any later one, so nothing is imported or compiled, and the kernel cache stays
empty. Real CLI processes, with an empty cache each."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import REPO

# Runs the CLI, then says which heavy modules the command imported.
PROBE = (
    "import sys; from missiond.cli import main; rc = main(sys.argv[1:]); "
    "heavy = sorted(m for m in ('numba', 'scipy', 'llvmlite') if m in sys.modules); "
    "print('IMPORTED', ','.join(heavy), file=sys.stderr); sys.exit(rc)"
)


def run_fresh(tmp_path: Path, *args: str) -> tuple[subprocess.CompletedProcess[str], Path]:
    cache = tmp_path / "numba-cache"
    cache.mkdir(exist_ok=True)
    env = {"PATH": "/usr/bin:/bin", "HOME": str(tmp_path), "NUMBA_CACHE_DIR": str(cache)}
    r = subprocess.run([sys.executable, "-c", PROBE, *args], cwd=REPO, env=env,
                       capture_output=True, text=True, timeout=120)
    return r, cache


@pytest.mark.parametrize("command", [
    ["plan", "configs/studio-raycast.yaml"],
    ["plan", "configs/studio-relaxation.yaml"],
    ["plan", "configs/studio-two-contacts.yaml"],
    ["reach", "configs/studio-relaxation.yaml", "--json"],
    ["fly"],
], ids=["plan-raycast", "plan-relaxation", "plan-two-contacts", "reach", "fly"])
def test_the_studio_needs_no_compiler(tmp_path: Path, command: list[str]) -> None:
    out = tmp_path / "plan.csv"
    args = [*command, "-o", str(out)] if command[0] == "plan" else command
    r, cache = run_fresh(tmp_path, *args)
    assert r.returncode == 0, r.stderr
    imported = r.stderr.rsplit("IMPORTED", 1)[1].strip()
    assert imported == "", f"{' '.join(command)} imported {imported}"
    assert not any(cache.rglob("*.nbi")), "a kernel was compiled"
    if command[0] == "plan":
        assert "EXACT" in r.stdout and out.stat().st_size > 0
