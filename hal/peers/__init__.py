"""Protocol-faithful simulated vehicles: the one simulated world (``hal.sim.world.SimWorld``)
behind a real wire protocol, so the real drivers are tested byte for byte.

* ``hal.peers.fotokite_peer``: a Fotokite Pro ground station on a pty or a TCP port.
* ``hal.peers.mavlink_peer``: a PX4-like MAVLink autopilot with a reel on UDP.

Peers run their own thread (``start()`` / ``stop()``, also context managers); an exception in
that thread is kept and re-raised by ``stop()`` / ``raise_if_failed()``, so a crash in the peer
fails the test that caused it.
"""
