"""`missiond install-service` writes a unit for this interpreter and checkout that verifies
cleanly, bounds memory and tasks, reaches a venv under a home directory, and never replaces a
unit without --force; the shipped unit is its output for the documented /opt/missiond install;
the mTLS Zenoh configs ship as package data and resolve from the installed package."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from missiond.cli import main
from missiond.commands.install_service import (
    DEFAULT_MEMORY_MAX,
    DEFAULT_TASKS_MAX,
    UnitSpec,
    home_paths,
    render_unit,
)
from missiond.zenoh_configs import bundled_zenoh_configs, resolve_zenoh_config_file
from planners.errors import InputError

REPO = Path(__file__).resolve().parents[1]
SHIPPED = REPO / "systemd" / "missiond.service"
needs_analyze = pytest.mark.skipif(
    shutil.which("systemd-analyze") is None,
    reason="systemd-analyze is not installed here (.ci/run installs it in CI)")


def keys(text: str) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for line in text.splitlines():
        if "=" in line and not line.startswith("#"):
            k, v = line.split("=", 1)
            out.setdefault(k, []).append(v)
    return out


def generated(capsys: pytest.CaptureFixture[str], *extra: str) -> str:
    assert main(["install-service", "--stdout", *extra]) == 0
    return capsys.readouterr().out


def verify(unit_text: str, tmp_path: Path) -> tuple[int, str]:
    unit = tmp_path / "missiond.service"
    unit.write_text(unit_text)
    r = subprocess.run(["systemd-analyze", "verify", "--man=no", "--recursive-errors=no",
                        str(unit)], capture_output=True, text=True, timeout=60)
    return r.returncode, r.stdout + r.stderr


def test_generated_unit_runs_this_interpreter_from_this_checkout_with_limits(capsys) -> None:
    k = keys(generated(capsys))
    exec_start = k["ExecStart"][0].split()
    assert exec_start[0] == sys.executable  # the venv's bin/python, not its resolved target
    assert exec_start[1:6] == ["-P", "-m", "missiond.cli", "run", "--config"]
    assert k["WorkingDirectory"] == [str(REPO)]
    assert k["MemoryMax"] == [DEFAULT_MEMORY_MAX]
    assert k["TasksMax"] == [str(DEFAULT_TASKS_MAX)]
    assert k["Type"] == ["notify"] and k["WatchdogSec"] == ["5s"]
    assert k["StateDirectory"] == ["missiond"] and k["DynamicUser"] == ["yes"]


def test_flags_reach_the_unit(capsys, tmp_path: Path) -> None:
    k = keys(generated(capsys, "--user", "pilot", "--state-dir", "/srv/missiond",
                       "--config", "/etc/missiond/field.yaml", "--memory-max", "512M",
                       "--tasks-max", "128", "--tls-key", "/etc/missiond/tls/missiond.key"))
    assert k["ExecStart"][0].endswith(
        "run --config /etc/missiond/field.yaml --state-dir /srv/missiond")
    assert k["User"] == ["pilot"] and "DynamicUser" not in k
    assert k["ReadWritePaths"] == ["/srv/missiond"] and "StateDirectory" not in k
    assert k["MemoryMax"] == ["512M"] and k["TasksMax"] == ["128"]
    assert k["LoadCredential"] == ["missiond.key:/etc/missiond/tls/missiond.key"]


@pytest.mark.parametrize("flags, says", [
    (("--state-dir", "/home/pilot/state"), "under a home directory"),
    (("--state-dir", "/srv/missiond"), "only /var/lib/NAME"),  # the dynamic user
    (("--config", "missiond.yaml"), "expected an absolute path"),
    (("--memory-max", "lots"), "--memory-max lots: expected bytes"),
    (("--tasks-max", "4"), "expected at least 16"),
])
def test_bad_flags_are_one_line_exit_2(capsys, flags, says) -> None:
    assert main(["install-service", "--stdout", *flags]) == 2
    err = capsys.readouterr().err
    assert says in err and err.count("\n") == 1


def test_a_venv_under_home_is_bound_read_only_into_an_empty_home() -> None:
    spec = UnitSpec(python="/home/pilot/missiond/.venv/bin/python",
                    working_dir="/home/pilot/missiond",
                    hidden_paths=home_paths(("/home/pilot/missiond", "/home/pilot/missiond/.venv",
                                             "/usr", "/root/.pyenv/versions/3.11.7")))
    k = keys(render_unit(spec))
    assert k["ProtectHome"] == ["tmpfs"]
    assert k["BindReadOnlyPaths"] == ["/home/pilot/missiond", "/root/.pyenv/versions/3.11.7"]
    plain = keys(render_unit(UnitSpec(python="/opt/m/.venv/bin/python", working_dir="/opt/m")))
    assert plain["ProtectHome"] == ["yes"] and "BindReadOnlyPaths" not in plain


def test_shipped_unit_is_the_generated_one_for_the_documented_install() -> None:
    spec = UnitSpec(python="/opt/missiond/.venv/bin/python", working_dir="/opt/missiond")
    assert SHIPPED.read_text() == render_unit(spec)


@needs_analyze
def test_generated_unit_verifies_with_empty_output(capsys, tmp_path: Path) -> None:
    # verify exits 0 on unknown keys and bad values (warnings only): the output must be empty
    rc, out = verify(generated(capsys), tmp_path)
    assert out == "" and rc == 0


@needs_analyze
def test_generated_home_venv_and_static_user_units_verify_with_empty_output(
        capsys, tmp_path: Path) -> None:
    spec = UnitSpec(python=sys.executable, working_dir="/home/pilot/missiond", user="pilot",
                    state_dir="/srv/missiond", hidden_paths=("/home/pilot/missiond",),
                    tls_key="/etc/missiond/tls/missiond.key", pythonpath="/home/pilot/missiond")
    rc, out = verify(render_unit(spec), tmp_path)
    assert out == "" and rc == 0


@needs_analyze
def test_shipped_unit_verifies_with_empty_output(tmp_path: Path) -> None:
    # the ExecStart binary must exist: point the copy at this interpreter
    text = SHIPPED.read_text().replace("/opt/missiond/.venv/bin/python", sys.executable)
    rc, out = verify(text, tmp_path)
    assert out == "" and rc == 0


def exposure(unit_text: str, tmp_path: Path) -> float:
    unit = tmp_path / "missiond.service"
    unit.write_text(unit_text)
    r = subprocess.run(["systemd-analyze", "security", "--offline=true", "--no-pager", str(unit)],
                       capture_output=True, text=True, timeout=60)
    m = re.search(r"Overall exposure level for \S+: (\d+\.\d+)", r.stdout + r.stderr)
    assert m, r.stdout + r.stderr
    return float(m.group(1))


@needs_analyze
def test_exposure_stays_at_what_docs_service_md_reports(capsys, tmp_path: Path) -> None:
    shipped = SHIPPED.read_text().replace("/opt/missiond/.venv/bin/python", sys.executable)
    assert exposure(shipped, tmp_path) <= 1.7
    home = UnitSpec(python=sys.executable, working_dir="/home/pilot/missiond",
                    hidden_paths=("/home/pilot/missiond",))
    assert exposure(render_unit(home), tmp_path) <= 1.8


@needs_analyze
def test_verify_catches_a_misspelt_limit(capsys, tmp_path: Path) -> None:
    rc, out = verify(generated(capsys).replace("TasksMax=", "TaskMax="), tmp_path)
    assert "TaskMax" in out


def test_writes_then_refuses_to_overwrite_without_force(capsys, tmp_path: Path) -> None:
    out = tmp_path / "units" / "missiond.service"
    assert main(["install-service", "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    assert f"wrote {out}" in printed
    assert f"systemctl link {out}" in printed  # not in a unit directory
    assert "systemctl daemon-reload" in printed
    assert "systemctl enable --now missiond.service" in printed
    first = out.read_text()
    assert keys(first)["WorkingDirectory"] == [str(REPO)]
    assert oct(out.stat().st_mode & 0o777) == "0o644"

    out.write_text("# edited by hand\n")
    assert main(["install-service", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "already exists; pass --force" in err and err.count("\n") == 1
    assert out.read_text() == "# edited by hand\n"
    assert main(["install-service", "-o", str(out), "--force"]) == 0
    assert out.read_text() == first


def test_stdout_writes_nothing(capsys, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    generated(capsys)
    assert list(tmp_path.iterdir()) == []


def test_an_unwritable_output_is_one_line_exit_2(capsys, tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main(["install-service", "-o", str(blocker / "missiond.service")]) == 2
    err = capsys.readouterr().err
    assert "cannot write the unit" in err and "--stdout" in err and err.count("\n") == 1


# ---------------------------------------------------------------- zenoh configs as package data


def test_zenoh_configs_resolve_from_the_package() -> None:
    shipped = bundled_zenoh_configs()
    assert set(shipped) == {"daemon-mtls.json5", "robot-mtls.json5"}
    path = Path(resolve_zenoh_config_file("missiond:daemon-mtls.json5"))
    assert path.read_bytes() == (REPO / "configs" / "zenoh" / "daemon-mtls.json5").read_bytes()
    assert resolve_zenoh_config_file("") == ""
    assert resolve_zenoh_config_file("/etc/missiond/zenoh.json5") == "/etc/missiond/zenoh.json5"
    with pytest.raises(InputError, match="expected one of missiond:daemon-mtls.json5"):
        resolve_zenoh_config_file("missiond:nope.json5")


def test_zenoh_configs_are_installed_as_package_data(tmp_path: Path) -> None:
    # build the packages as pip would (setuptools build_py reads pyproject.toml's package-data)
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(REPO / name, src / name)
    for name in ("planners", "hal", "missiond", "configs"):
        shutil.copytree(REPO / name, src / name, symlinks=True,
                        ignore=shutil.ignore_patterns("__pycache__"))
    lib = tmp_path / "lib"
    r = subprocess.run([sys.executable, "-c", "from setuptools import setup; setup()", "-q",
                        "build_py", "--build-lib", str(lib)],
                       cwd=src, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    r = subprocess.run(
        [sys.executable, "-P", "-c", "from missiond.zenoh_configs import "
         "resolve_zenoh_config_file as f; print(f('missiond:daemon-mtls.json5'))"],
        cwd="/", env={"PYTHONPATH": str(lib), "PATH": "/usr/bin:/bin"},
        capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    installed = Path(r.stdout.strip())
    assert installed == lib / "missiond" / "data" / "zenoh" / "daemon-mtls.json5"
    assert installed.read_bytes() == (REPO / "configs" / "zenoh" / "daemon-mtls.json5").read_bytes()


# ------------------------------------------------ the unit's command as systemd runs it


def test_the_units_command_starts_the_daemon_as_systemd_would(capsys, tmp_path: Path) -> None:
    # no PID-1 systemd here: run ExecStart= in WorkingDirectory= with the unit's Environment=
    # and what systemd adds (STATE_DIRECTORY, CACHE_DIRECTORY, NOTIFY_SOCKET), and wait for
    # READY=1 on the notify socket; then SIGTERM, as `systemctl stop` sends
    import os
    import shlex
    import signal
    import socket

    from tests.conftest import free_endpoint

    config = tmp_path / "missiond.yaml"
    config.write_text(f"zenoh:\n  listen: [{free_endpoint()}]\n")
    k = keys(generated(capsys, "--config", str(config)))
    argv = shlex.split(k["ExecStart"][0])
    env = {"PATH": "/usr/bin:/bin", "STATE_DIRECTORY": str(tmp_path / "state"),
           "CACHE_DIRECTORY": os.environ.get("NUMBA_CACHE_DIR", str(tmp_path / "cache"))}
    env.update(v.split("=", 1) for v in k["Environment"])
    (tmp_path / "state").mkdir()
    sock_path = str(tmp_path / "notify.sock")
    with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as sock:
        sock.bind(sock_path)
        sock.settimeout(90)
        env["NOTIFY_SOCKET"] = sock_path
        log = (tmp_path / "daemon.log").open("wb")
        proc = subprocess.Popen(argv, cwd=k["WorkingDirectory"][0], env=env,
                                stdout=log, stderr=subprocess.STDOUT)
        try:
            messages = [sock.recv(4096).decode()]
            while not any("READY=1" in m.split("\n") for m in messages):
                messages.append(sock.recv(4096).decode())  # STATUS= lines may come first
        finally:
            proc.send_signal(signal.SIGTERM)
            rc = proc.wait(timeout=60)
            log.close()
    assert rc == 0, (tmp_path / "daemon.log").read_text()
    assert any((tmp_path / "state").iterdir())  # the journal went to STATE_DIRECTORY


def test_the_default_session_warns_that_it_is_unauthenticated_and_mtls_does_not() -> None:
    import zenoh

    from missiond.wire.session import session_config
    from missiond.zenoh_configs import unauthenticated_warning

    listen = ["tcp/127.0.0.1:7447"]
    plain = session_config(listen=listen)
    warning = unauthenticated_warning(plain, listen, "groundrobot/uav/alive")
    assert warning == (
        "zenoh: commands and the ground-robot token groundrobot/uav/alive are unauthenticated: "
        "any peer that reaches tcp/127.0.0.1:7447 can command the vehicle, and by declaring "
        "then dropping groundrobot/uav/alive trigger the ground_robot_link_lost failsafe; use "
        "mutual TLS (missiond:daemon-mtls.json5, docs/service.md)")
    assert "token" not in (unauthenticated_warning(plain, listen, "") or "token")
    mtls = session_config(listen=["tls/127.0.0.1:7447"],
                          config_file=resolve_zenoh_config_file("missiond:daemon-mtls.json5"))
    assert unauthenticated_warning(mtls, ["tls/127.0.0.1:7447"], "groundrobot/uav/alive") is None
    # TLS without access control still lets any CA-signed peer command: still a warning
    no_acl = zenoh.Config.from_file(resolve_zenoh_config_file("missiond:daemon-mtls.json5"))
    no_acl.insert_json5("access_control/enabled", "false")
    assert unauthenticated_warning(no_acl, [], "groundrobot/uav/alive") is not None


def test_an_interpreter_without_the_daemons_dependencies_is_refused(capsys, tmp_path: Path) -> None:
    bare = tmp_path / "bare"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(bare)], check=True,
                   timeout=120)
    assert main(["install-service", "--stdout", "--python", str(bare / "bin" / "python")]) == 2
    err = capsys.readouterr().err
    assert "cannot import numpy" in err and err.count("\n") == 1
    assert main(["install-service", "--stdout", "--python", str(tmp_path / "nope")]) == 2
    assert "not an executable interpreter" in capsys.readouterr().err
