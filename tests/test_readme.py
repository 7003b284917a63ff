"""The README's test command is exactly what CI runs, and its commands exist."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    first_screen = text.split("## What is where")[0]
    return re.findall(r"```bash\n(.+?)\n```", first_screen, flags=re.S)


def test_readme_first_screen_gives_exactly_two_commands() -> None:
    commands = _readme_commands()
    assert len(commands) == 2
    assert all("\n" not in c for c in commands)


def test_ci_runs_the_readme_test_command_verbatim() -> None:
    ci_lines = (ROOT / ".ci" / "run").read_text().splitlines()
    assert _readme_commands()[1] in ci_lines


def test_readme_main_job_uses_a_real_subcommand() -> None:
    from missiond.cli import COMMAND_MODULES

    main_job = _readme_commands()[0]
    sub = main_job.split(".venv/bin/missiond ")[1].split()[0]
    assert sub.replace("-", "_") in COMMAND_MODULES
