"""The ``missiond`` command line: one sub-command per module in ``missiond.commands``.

Only this entry point turns errors into exit codes: status 2 and one line on stderr for bad
input (``planners.errors.InputError``), never a traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import logging
import os
import sys
from collections.abc import Sequence

from planners.errors import InputError, MissiondError

# Each module defines ``register(subparsers)`` and sets ``func(args) -> int`` on its parser.
# Heavy imports (numba kernels, zenoh, matplotlib) happen inside ``func``, so ``--help`` is fast.
COMMAND_MODULES = (
    "plan",        # missiond plan MISSION.yaml -o PLAN.csv
    "reach",       # missiond reach MISSION.yaml --json
    "fly",         # missiond fly MISSION.yaml | --plan PLAN.csv
    "experiment",  # missiond experiment paper
    "replay_log",  # missiond replay-log LOG.txt [--simulate]
    "calibrate",   # missiond calibrate LOG... -o PARAMS.yaml
    "run",         # missiond run (the daemon)
    "cmd",         # missiond cmd VERB (Zenoh client)
    "simulate",    # missiond simulate fotokite|mavlink
    "dashboard",   # missiond dashboard
    "router",      # missiond router (a fleet's Zenoh router)
    "plot",        # missiond plot
    "demo",        # missiond demo robot
    "install_service",  # missiond install-service [--stdout | -o PATH]
)

# planners.kernel_cache's locator (entries valid while the package's sources are unchanged)
# first, then numba's own for everything else; spelled here so ``--help`` imports no numba
KERNEL_CACHE_LOCATORS = (
    "planners.kernel_cache.PackageStampLocator,UserProvidedCacheLocator,InTreeCacheLocator,"
    "UserWideCacheLocator,IPythonCacheLocator,ZipCacheLocator"
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="missiond",
        description="Mission controller for tethered UAVs (plan, fly, serve over Zenoh).",
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        module = importlib.import_module(f"missiond.commands.{name}")
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    os.environ.setdefault("NUMBA_CACHE_DIR", _default_cache_dir())
    os.environ.setdefault("NUMBA_CACHE_LOCATOR_CLASSES", KERNEL_CACHE_LOCATORS)
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(name)s: %(message)s",
        stream=sys.stderr,
    )
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except InputError as exc:
        print(f"missiond: {exc}", file=sys.stderr)
        return 2
    except MissiondError as exc:
        print(f"missiond: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # the reader went away (`missiond fly | head`): nothing to report
        with contextlib.suppress(OSError):
            sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - flushed at exit, not by us
        return 141
    except Exception as exc:  # a bug, not bad input: one line unless -v asks for the trace
        if args.verbose:
            raise
        print(f"missiond: internal error: {type(exc).__name__}: {exc} (run with -v for the "
              "traceback and report it)", file=sys.stderr)
        return 3


def _default_cache_dir() -> str:
    base = os.environ.get("CACHE_DIRECTORY") or os.environ.get("XDG_CACHE_HOME")
    if not base:
        base = os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base.split(":")[0], "missiond", "numba")


if __name__ == "__main__":
    sys.exit(main())
