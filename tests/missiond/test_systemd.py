"""The systemd unit passes ``systemd-analyze verify`` silently and says what the daemon does."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

UNIT = Path(__file__).resolve().parents[2] / "systemd" / "missiond.service"


def _missiond_exe() -> str:
    exe = Path(sys.executable).parent / "missiond"
    if not exe.exists():
        pytest.skip("missiond console script not installed in this environment")
    return str(exe)


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="needs systemd-analyze")
def test_unit_verifies_with_empty_output(tmp_path: Path) -> None:
    # verify returns 0 even for unknown keys (it only warns), so the output must be empty;
    # the ExecStart binary must exist, so the copy points at this environment's missiond
    text = UNIT.read_text()
    text = re.sub(r"^ExecStart=\S+", f"ExecStart={_missiond_exe()}", text, flags=re.M)
    unit = tmp_path / "missiond.service"
    unit.write_text(text)
    r = subprocess.run(
        ["systemd-analyze", "verify", "--man=no", "--recursive-errors=no", str(unit)],
        capture_output=True, text=True, timeout=60,
    )
    assert r.stdout + r.stderr == ""
    assert r.returncode == 0


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="needs systemd-analyze")
def test_verify_really_catches_a_bad_key(tmp_path: Path) -> None:
    text = UNIT.read_text().replace("WatchdogSec=", "WatchdogSecs=")
    text = re.sub(r"^ExecStart=\S+", f"ExecStart={_missiond_exe()}", text, flags=re.M)
    unit = tmp_path / "missiond.service"
    unit.write_text(text)
    r = subprocess.run(["systemd-analyze", "verify", "--man=no", str(unit)],
                       capture_output=True, text=True, timeout=60)
    assert "WatchdogSecs" in r.stdout + r.stderr


def test_unit_is_a_notify_service_with_watchdog_restart_state_and_hardening() -> None:
    keys: dict[str, list[str]] = {}
    for line in UNIT.read_text().splitlines():
        if "=" in line and not line.startswith("#"):
            k, v = line.split("=", 1)
            keys.setdefault(k.strip(), []).append(v.strip())
    assert keys["Type"] == ["notify"]
    assert keys["Restart"] == ["on-failure"]
    assert keys["StateDirectory"] == ["missiond"]
    assert keys["WatchdogSec"] and keys["KillSignal"] == ["SIGTERM"]
    assert " run " in keys["ExecStart"][0] + " "
    for hardening in ("NoNewPrivileges", "ProtectSystem", "ProtectHome", "PrivateTmp",
                      "DynamicUser", "SystemCallFilter", "RestrictAddressFamilies"):
        assert hardening in keys, hardening
