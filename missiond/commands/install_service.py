"""`missiond install-service`: write a systemd unit for this interpreter and this checkout.

The shipped ``systemd/missiond.service`` is this command's output for the documented install
(checkout in ``/opt/missiond``, venv in ``/opt/missiond/.venv``; see ``docs/service.md``), and a
test keeps the two identical. Anywhere else, run this command from the venv that should serve.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from planners.errors import InputError

DEFAULT_OUTPUT = "/etc/systemd/system/missiond.service"
DEFAULT_CONFIG = "/etc/missiond/missiond.yaml"
DEFAULT_STATE_DIR = "/var/lib/missiond"
# measured: ~200 MiB RSS flying the studio mission (docs/reliability.md soak: 197.9 MiB max);
# 1 GiB leaves room for large maps and plans and stops an input that escaped its budget
# long before the host swaps. No MemoryHigh=: throttling would stall the control loop (and
# then the watchdog); a clean OOM kill, restart and journal restore is the better failure.
DEFAULT_MEMORY_MAX = "1G"
# measured: 12 threads idle, 55 while planning on 2 cores (zenoh's runtime, numba and the
# asyncio executor grow with the core count); 256 stays clear of that on a 16-core host and
# still stops a thread or fork runaway
DEFAULT_TASKS_MAX = 256
# the directories ProtectHome= hides; a venv or checkout below them has to be bound back in
HOME_ROOTS = ("/home", "/root", "/run/user")
UNIT_DIRS = ("/etc/systemd/system", "/run/systemd/system", "/usr/lib/systemd/system",
             "/lib/systemd/system")


@dataclass(frozen=True)
class UnitSpec:
    """What a unit needs to know about the install it serves (all paths absolute)."""

    python: str                    # the interpreter, unresolved: a venv's bin/python
    working_dir: str               # the checkout (relative mission paths resolve here)
    config: str = DEFAULT_CONFIG
    user: str = ""                 # "" -> DynamicUser=yes
    state_dir: str = DEFAULT_STATE_DIR
    pythonpath: str = ""           # set when the checkout is not installed into the venv
    hidden_paths: tuple[str, ...] = ()  # under HOME_ROOTS: bound read-only into the sandbox
    tls_key: str = ""              # the Zenoh TLS private key, passed as a credential
    memory_max: str = DEFAULT_MEMORY_MAX
    tasks_max: int = DEFAULT_TASKS_MAX


def under(path: str, root: str) -> bool:
    p, r = PurePosixPath(path), PurePosixPath(root)
    return p == r or r in p.parents


def home_paths(paths: tuple[str, ...]) -> tuple[str, ...]:
    """The paths ProtectHome= would hide, without any that another one already contains."""
    hidden = sorted({p for p in paths if any(under(p, r) for r in HOME_ROOTS)})
    return tuple(p for p in hidden if not any(q != p and under(p, q) for q in hidden))


def state_directory_name(state_dir: str) -> str | None:
    """``/var/lib/X`` -> ``X`` (systemd's StateDirectory=), else None."""
    return state_dir[len("/var/lib/"):] if state_dir.startswith("/var/lib/") else None


def render_unit(spec: UnitSpec) -> str:
    """The unit text. systemd has no trailing comments, so every comment sits on its own line."""
    state_name = state_directory_name(spec.state_dir)
    exec_start = (f"{spec.python} -P -m missiond.cli run --config {spec.config}"
                  + ("" if state_name else f" --state-dir {spec.state_dir}"))
    lines = [
        "# missiond: the tethered-UAV mission controller as a systemd service.",
        "# Written by `missiond install-service` (docs/service.md explains each setting).",
        "# systemd has no trailing comments: every comment sits on its own line.",
        "[Unit]",
        "Description=Tethered-UAV mission controller (missiond)",
        f"Documentation=file://{spec.working_dir}/docs/service.md",
        "After=network-online.target",
        "Wants=network-online.target",
        "StartLimitIntervalSec=600",
        "StartLimitBurst=5",
        "",
        "[Service]",
        "# READY=1 after start-up (zenoh open, vehicle connected, journal restored)",
        "Type=notify",
        "NotifyAccess=main",
        "# this interpreter; -P keeps the working directory off sys.path",
        f"ExecStart={exec_start}",
        "# relative mission paths (cmd load) and the default load directory resolve here,",
        "# never in / (systemd's default)",
        f"WorkingDirectory={spec.working_dir}",
    ]
    if spec.pythonpath:
        lines += ["# the checkout is not installed into this interpreter's environment",
                  f"Environment=PYTHONPATH={spec.pythonpath}"]
    lines += [
        "# WATCHDOG=1 comes from the control loop only while it is healthy; silence -> SIGABRT"
        " -> restart",
        "WatchdogSec=5s",
        "TimeoutStartSec=60s",
        "# SIGTERM lands (or holds, per failsafe.on_sigterm) and then exits; landing takes time",
        "TimeoutStopSec=90s",
        "KillSignal=SIGTERM",
        "Restart=on-failure",
        "RestartSec=2s",
        "Environment=PYTHONUNBUFFERED=1",
        "# ~200 MiB and 12-55 threads in flight; past MemoryMax the kernel kills the daemon,",
        "# systemd restarts it and the journal restores the flight (no MemoryHigh=: throttling",
        "# would stall the control loop)",
        f"MemoryMax={spec.memory_max}",
        f"TasksMax={spec.tasks_max}",
    ]
    if state_name:
        lines += ["# the journal lives here and survives restarts ($STATE_DIRECTORY)",
                  f"StateDirectory={state_name}",
                  "StateDirectoryMode=0750"]
    else:
        lines += ["# the journal lives here (made and owned by the operator; see docs/service.md)",
                  f"ReadWritePaths={spec.state_dir}"]
    lines += ["CacheDirectory=missiond", "ConfigurationDirectory=missiond"]
    if spec.tls_key:
        lines += ["# the Zenoh TLS key stays root-only on disk; the daemon reads its copy at",
                  "# /run/credentials/<unit name>/missiond.key (name it in the Zenoh config)",
                  f"LoadCredential=missiond.key:{spec.tls_key}"]
    if spec.user:
        lines += [f"User={spec.user}"]
    else:
        lines += ["# a fresh uid per start, owning only the state and cache directories",
                  "DynamicUser=yes"]
    lines += [
        "# serial ground stations (Fotokite) and USB telemetry radios",
        "SupplementaryGroups=dialout",
        "# closed: these plus /dev/null, zero, full, random, urandom; nothing else",
        "DevicePolicy=closed",
        "DeviceAllow=char-ttyACM rw",
        "DeviceAllow=char-ttyUSB rw",
        "NoNewPrivileges=yes",
        "ProtectSystem=strict",
    ]
    if spec.hidden_paths:
        lines += [
            "# the venv or checkout lives under a home directory: an empty read-only tmpfs",
            "# replaces /home, /root and /run/user, and only these paths come back, read-only.",
            "# Stricter than ProtectHome=read-only (which shows every home, keys included),",
            "# and the mount points systemd makes for them are traversable even when the home",
            "# directory itself is 0700.",
            "ProtectHome=tmpfs",
        ]
        lines += [f"BindReadOnlyPaths={p}" for p in spec.hidden_paths]
    else:
        lines += ["ProtectHome=yes"]
    lines += [
        "PrivateTmp=yes",
        "PrivateMounts=yes",
        "# other processes' /proc entries are invisible (the daemon reads only its own)",
        "ProtectProc=invisible",
        "ProtectKernelTunables=yes",
        "ProtectKernelModules=yes",
        "ProtectKernelLogs=yes",
        "ProtectControlGroups=yes",
        "ProtectClock=yes",
        "ProtectHostname=yes",
        "RestrictAddressFamilies=AF_UNIX AF_INET AF_INET6 AF_NETLINK",
        "RestrictNamespaces=yes",
        "RestrictRealtime=yes",
        "RestrictSUIDSGID=yes",
        "LockPersonality=yes",
        "SystemCallArchitectures=native",
        "SystemCallFilter=@system-service",
        "CapabilityBoundingSet=",
        "UMask=0027",
        "# numba JIT and ctypes/libffi callbacks need writable+executable pages",
        "MemoryDenyWriteExecute=no",
        "",
        "[Install]",
        "WantedBy=multi-user.target",
    ]
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------- this install


def package_checkout() -> Path | None:
    """The checkout the running ``missiond`` package comes from, or None when it was
    installed into site-packages (no pyproject.toml beside it)."""
    import missiond

    root = Path(missiond.__file__).resolve().parent.parent
    return root if (root / "pyproject.toml").is_file() else None


@dataclass(frozen=True)
class InterpreterProbe:
    """What ``python -P`` sees from ``/`` without PYTHONPATH, as the unit's ExecStart will."""

    package_dir: str   # the ``missiond`` it imports ("" when it imports none)
    prefix: str        # sys.prefix: the venv
    base_prefix: str   # sys.base_prefix: the interpreter the venv was made from
    missing: tuple[str, ...] = ()  # the daemon's dependencies it cannot find


# the modules `missiond run` needs (pyproject's dependencies the daemon imports)
DAEMON_IMPORTS = ("numpy", "scipy", "numba", "yaml", "zenoh")
_PROBE = f"""import importlib.util, json, os, sys
try:
    import missiond
    pkg = os.path.dirname(os.path.realpath(missiond.__file__))
except ImportError:
    pkg = ""
missing = [m for m in {DAEMON_IMPORTS!r} if importlib.util.find_spec(m) is None]
print(json.dumps([pkg, sys.prefix, sys.base_prefix, missing]))
"""


def probe_interpreter(python: str) -> InterpreterProbe:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    try:
        r = subprocess.run([python, "-P", "-c", _PROBE], capture_output=True, text=True,
                           timeout=60, cwd="/", env=env)
        pkg, prefix, base, missing = json.loads(r.stdout)
    except (OSError, subprocess.TimeoutExpired, ValueError, TypeError) as exc:
        raise InputError(f"--python {python}: cannot run it as a Python 3.11+ interpreter "
                         f"({exc.__class__.__name__})") from None
    return InterpreterProbe(str(pkg), str(prefix), str(base), tuple(map(str, missing)))


def spec_for_this_install(args: argparse.Namespace) -> UnitSpec:
    """A UnitSpec for the interpreter running this command and the checkout it imports."""
    import missiond

    python = os.path.abspath(args.python or sys.executable)
    if not os.access(python, os.X_OK):
        raise InputError(f"--python {python}: not an executable interpreter")
    checkout = package_checkout()
    state_dir = _absolute(args.state_dir, "--state-dir")
    if any(under(state_dir, r) for r in HOME_ROOTS):
        raise InputError(f"--state-dir {state_dir}: the journal cannot live under a home "
                         "directory (ProtectHome= hides them); use /var/lib/NAME or /srv/NAME")
    if not args.user and state_directory_name(state_dir) is None:
        raise InputError(f"--state-dir {state_dir}: with the dynamic user only /var/lib/NAME "
                         "works (systemd makes and owns it); pass --user for another place")
    working_dir = _absolute(args.working_dir or (str(checkout) if checkout else state_dir),
                            "--working-dir")
    config = _absolute(args.config, "--config")
    package_dir = str(Path(missiond.__file__).resolve().parent)
    probe = probe_interpreter(python)
    if probe.missing:
        raise InputError(f"--python {python}: cannot import {', '.join(probe.missing)}; "
                         "install missiond into that environment (pip install -e .)")
    pythonpath = ""
    if probe.package_dir != package_dir:
        if checkout is None:
            raise InputError(f"--python {python}: it does not import this missiond "
                             f"({package_dir}); install missiond into it, or run "
                             "install-service with it")
        pythonpath = str(checkout)  # the checkout is not installed into that interpreter
    readable: tuple[str, ...] = (working_dir, probe.prefix, probe.base_prefix,
                                 os.path.dirname(os.path.realpath(python)),
                                 os.path.dirname(config))
    if pythonpath:
        readable += (pythonpath,)
    tls_key = _absolute(args.tls_key, "--tls-key") if args.tls_key else ""
    if not re.fullmatch(r"[1-9][0-9]*[KMGT]?|[1-9][0-9]?%", args.memory_max):
        raise InputError(f"--memory-max {args.memory_max}: expected bytes with an optional "
                         "K, M, G or T suffix (1G, 512M) or a percentage of RAM (50%)")
    if args.tasks_max < 16:
        raise InputError(f"--tasks-max {args.tasks_max}: expected at least 16 (the daemon "
                         "runs 12 threads idle)")
    return UnitSpec(python=python, working_dir=working_dir, config=config, user=args.user or "",
                    state_dir=state_dir, pythonpath=pythonpath, hidden_paths=home_paths(readable),
                    tls_key=tls_key, memory_max=args.memory_max, tasks_max=args.tasks_max)


def _absolute(path: str, flag: str) -> str:
    if not os.path.isabs(path):
        raise InputError(f"{flag} {path}: expected an absolute path")
    return os.path.normpath(path)


def unreadable_ancestors(spec: UnitSpec) -> list[str]:
    """Directories outside the home roots the dynamic user could not enter (no o+x)."""
    if spec.user:
        return []
    bad: list[str] = []
    for target in (spec.working_dir, os.path.dirname(spec.python)):
        p = Path(target)
        for d in (p, *p.parents):
            if any(under(str(d), r) for r in HOME_ROOTS):
                continue  # bound back in through its own mount points
            try:
                if not d.stat().st_mode & 0o001 and str(d) not in bad:
                    bad.append(str(d))
            except OSError:
                continue
    return bad


def next_steps(spec: UnitSpec, output: str, checkout: Path | None) -> list[str]:
    """The commands the operator runs after the unit is written."""
    name = os.path.basename(output)
    steps: list[str] = []
    if not os.path.exists(spec.config):
        example = f"{checkout}/configs/missiond.yaml" if checkout else "configs/missiond.yaml"
        steps.append(f"install -D -m 0644 {example} {spec.config}")
    if spec.user and state_directory_name(spec.state_dir) is None:
        steps.append(f"install -d -o {spec.user} -m 0750 {spec.state_dir}")
    if os.path.dirname(os.path.abspath(output)) not in UNIT_DIRS:
        steps.append(f"systemctl link {os.path.abspath(output)}")
    steps += ["systemctl daemon-reload", f"systemctl enable --now {name}",
              f"systemctl status {name}", f"journalctl -u {name} -f"]
    return steps


def write_unit(text: str, output: str, *, force: bool) -> None:
    """Write the unit (mode 0644) through a temporary file; an existing one only with force."""
    path = Path(output)
    if path.exists() and not force:
        raise InputError(f"{output}: already exists; pass --force to replace it")
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_text(text, encoding="utf-8")
        tmp.chmod(0o644)
        os.replace(tmp, path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        raise InputError(f"{output}: cannot write the unit: {exc.strerror or exc}; run as "
                         "root, pick another --output, or print it with --stdout") from None


# ---------------------------------------------------------------- the verb


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "install-service",
        help="write a systemd unit for this interpreter and checkout",
        description="Write a systemd unit that runs `missiond run` with this interpreter, from "
        "this checkout, with memory and task limits and a sandbox that still reaches a venv "
        "under /home or /root. Prints the path and the systemctl commands to run.",
    )
    p.add_argument("-o", "--output", default=DEFAULT_OUTPUT, metavar="PATH",
                   help=f"where to write the unit (default {DEFAULT_OUTPUT})")
    p.add_argument("--stdout", action="store_true",
                   help="print the unit instead of writing it (needs no root)")
    p.add_argument("--force", action="store_true", help="replace an existing unit file")
    p.add_argument("--user", default="", metavar="NAME",
                   help="run as this user (default: a dynamic user made per start)")
    p.add_argument("--state-dir", default=DEFAULT_STATE_DIR, metavar="DIR",
                   help=f"the journal directory (default {DEFAULT_STATE_DIR})")
    p.add_argument("--config", default=DEFAULT_CONFIG, metavar="FILE",
                   help=f"the daemon config the unit passes (default {DEFAULT_CONFIG})")
    p.add_argument("--working-dir", default="", metavar="DIR",
                   help="the daemon's working directory (default: this checkout)")
    p.add_argument("--python", default="", metavar="PATH",
                   help="the interpreter (default: the one running this command)")
    p.add_argument("--tls-key", default="", metavar="FILE",
                   help="the Zenoh TLS private key, handed to the daemon as a credential "
                   "(LoadCredential=; see docs/security.md)")
    p.add_argument("--memory-max", default=DEFAULT_MEMORY_MAX, metavar="SIZE",
                   help=f"MemoryMax= (default {DEFAULT_MEMORY_MAX})")
    p.add_argument("--tasks-max", type=int, default=DEFAULT_TASKS_MAX, metavar="N",
                   help=f"TasksMax= (default {DEFAULT_TASKS_MAX})")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    spec = spec_for_this_install(args)
    text = render_unit(spec)
    notes = [f"warning: the dynamic user cannot enter {d} (no o+x); pass --user or chmod o+x"
             for d in unreadable_ancestors(spec)]
    if args.stdout:
        sys.stdout.write(text)
        for note in notes:
            print(note, file=sys.stderr)
        return 0
    write_unit(text, args.output, force=args.force)
    print(f"wrote {args.output}")
    for note in notes:
        print(note)
    print("then, as root:")
    for step in next_steps(spec, args.output, package_checkout()):
        print(f"  {step}")
    return 0
