"""ROS 2 face benchmark: what publishing telemetry through ``Ros2Face`` costs the control loop,
what the encoding costs the sender thread, and a Trigger service round trip.

Two peer sessions on a free loopback port: the daemon's (with the face) and a ROS 2 robot's
that subscribes to every data key of the domain, so every sample is really put on the wire. An
asyncio loop ticks at ``--rate`` and calls ``publish_telemetry`` with a telemetry sample
(``docs/protocol.md``, a contact stack of ``--contacts``) each tick, ``publish_diagnostics`` once
a second; the time each call takes on the loop is the control loop's cost. The sender's cost is
measured separately: building and CDR-encoding the pose, tether and contacts messages of one
sample, back to back. Then ``--calls`` Trigger calls (``land``) from the robot's session.

    .venv/bin/python bench/bench_ros2.py [--duration 10] [--rate 20] [--contacts 4] [--json]

Target (issue 16): the ROS 2 face costs the control loop < 1 ms p99 at 20 Hz.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from missiond.ros2 import Ros2Face, messages, types, wire  # noqa: E402
from missiond.wire.session import session_config  # noqa: E402
from tests.conftest import free_endpoint  # noqa: E402

TARGET_P99_MS = 1.0


def sample(i: int, n_contacts: int) -> dict[str, Any]:
    return {
        "t": time.time(), "id": "uav", "state": "executing", "reason": "airborne",
        "waypoint_index": i % 16, "waypoint_count": 16,
        "position": [2.0 + 0.001 * i, 2.42, 1.26],
        "setpoint": {"r": 3.316, "elevation": 0.31, "azimuth": 0.83},
        "reading": {"r": 3.316, "elevation": 0.31, "azimuth": 0.83},
        "contacts": [[0.05 + k, 0.05, 0.05] for k in range(n_contacts)],
        "static_length": 2.222, "cross_track": 0.2, "health": ["ok"], "planning": None,
        "failsafe": [], "executor": "flying", "vehicle_phase": "flying",
    }


def ms(values: list[float]) -> dict[str, float]:
    a = np.asarray(values) * 1e3
    return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)),
            "max": float(a.max()), "n": len(values)}


def encode_cost(n_contacts: int, repeats: int) -> list[float]:
    """Seconds to build and encode one sample's pose, tether and contacts (the sender's work)."""
    costs = []
    for i in range(repeats):
        s = sample(i, n_contacts)
        t0 = time.perf_counter()
        types.serialize(messages.pose_from_sample(s), types.POSE_STAMPED)
        types.serialize(messages.tether_from_sample(s), types.FLOAT64_MULTI_ARRAY)
        types.serialize(messages.contacts_from_sample(s), types.POSE_ARRAY)
        costs.append(time.perf_counter() - t0)
    return costs


async def run(args: argparse.Namespace) -> dict[str, Any]:
    ep = free_endpoint()
    daemon = zenoh.open(session_config(listen=[ep]))
    robot = zenoh.open(session_config(connect=[ep]))
    received = {"n": 0}

    def on_sample(_: zenoh.Sample) -> None:
        received["n"] += 1

    sub = robot.declare_subscriber("0/**", on_sample)
    face = Ros2Face(daemon, 0, "/uav")
    face.serve(lambda verb, _args: {"ok": True, "state": "landing", "reason": f"{verb} command"})
    await asyncio.sleep(0.5)
    loop_costs: list[float] = []
    period = 1.0 / args.rate
    ticks = int(args.duration * args.rate)
    next_t = time.perf_counter()
    for i in range(ticks):
        s = sample(i, args.contacts)
        t0 = time.perf_counter()
        face.publish_telemetry(s)
        if i % int(args.rate) == 0:
            face.publish_diagnostics(s)
        loop_costs.append(time.perf_counter() - t0)
        next_t += period
        await asyncio.sleep(max(0.0, next_t - time.perf_counter()))
    await asyncio.sleep(0.3)

    land_key = face.services["land"].key

    def calls() -> list[float]:
        rtts = []
        for seq in range(1, args.calls + 1):
            t0 = time.perf_counter()
            replies = list(robot.get(land_key, payload=b"\x00\x01\x00\x00\x00",
                                     attachment=wire.encode_attachment(seq, time.time_ns(),
                                                                       bytes(16)),
                                     timeout=5.0))
            rtts.append(time.perf_counter() - t0)
            assert replies and replies[0].ok is not None
        return rtts

    rtts = await asyncio.to_thread(calls)
    dropped = face.dropped_telemetry
    face.close()
    sub.undeclare()
    robot.close()
    daemon.close()
    return {
        "rate_hz": args.rate, "duration_s": args.duration, "contacts": args.contacts,
        "loop_cost_ms": ms(loop_costs),
        "sender_encode_ms": ms(encode_cost(args.contacts, 1000)),
        "trigger_round_trip_ms": ms(rtts),
        "samples_received": received["n"], "samples_dropped": dropped,
        "target_loop_p99_ms": TARGET_P99_MS,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--duration", type=float, default=10.0)
    p.add_argument("--rate", type=float, default=20.0)
    p.add_argument("--contacts", type=int, default=4)
    p.add_argument("--calls", type=int, default=200)
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    result = asyncio.run(run(args))
    if args.json:
        print(json.dumps(result, indent=2))
        return
    lc, enc = result["loop_cost_ms"], result["sender_encode_ms"]
    rt = result["trigger_round_trip_ms"]
    print(f"control loop cost per tick ({lc['n']} ticks at {args.rate:g} Hz): "
          f"p50 {lc['p50']:.3f} ms, p99 {lc['p99']:.3f} ms, max {lc['max']:.3f} ms "
          f"(target p99 < {TARGET_P99_MS} ms: {'ok' if lc['p99'] < TARGET_P99_MS else 'MISSED'})")
    print(f"sender: build + CDR-encode pose, tether, contacts: p50 {enc['p50']:.3f} ms, "
          f"p99 {enc['p99']:.3f} ms")
    print(f"Trigger round trip ({rt['n']} calls): p50 {rt['p50']:.2f} ms, p99 {rt['p99']:.2f} ms")
    print(f"samples received by the robot: {result['samples_received']}, "
          f"dropped by the writer: {result['samples_dropped']}")


if __name__ == "__main__":
    main()
