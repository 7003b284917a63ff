"""``missiond cmd`` ends on Ctrl-C while its query waits: a real Zenoh peer on loopback
serves the command's key and holds the query (a daemon busy planning), and SIGINT reaches
the waiting ``missiond cmd`` process long before its 30 s timeout."""

from __future__ import annotations

import signal
import subprocess
import threading
import time
from typing import Any

import zenoh

from missiond.wire.contract import cmd_key
from missiond.wire.session import session_config
from tests.conftest import free_port, missiond_argv


def test_ctrl_c_ends_a_cmd_waiting_for_its_reply() -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    asked = threading.Event()
    held: list[Any] = []

    def hold(query: Any) -> None:  # keep the query open: never reply
        held.append(query)
        asked.set()

    with zenoh.open(session_config(listen=[endpoint])) as session:
        queryable = session.declare_queryable(cmd_key("uav1", "status"), hold)
        proc = subprocess.Popen(
            [*missiond_argv(), "cmd", "status", "--id", "uav1", "--connect", endpoint,
             "--timeout", "30"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            assert asked.wait(15.0), "missiond cmd never asked"
            time.sleep(0.5)  # well inside its wait for the reply
            assert proc.poll() is None, proc.communicate()
            sent = time.monotonic()
            proc.send_signal(signal.SIGINT)
            rc = proc.wait(timeout=10.0)
            ended_s = time.monotonic() - sent
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            queryable.undeclare()
            held.clear()
    assert rc == 130, proc.communicate()
    assert ended_s < 2.0, f"SIGINT took {ended_s:.1f} s to end the wait"
