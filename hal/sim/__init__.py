"""The in-process simulated world (``SimWorld``) and the ``SimVehicle`` backend over it.

A room per job:
- ``world``: the world's state and its step (configuration and faults, the drive and reel,
  disturbances, sensing at the sensor rate, the truth log);
- ``tether``: the physical string, wrapping on box edges and unwrapping by its own geometry;
- ``geometry``: exact checks against the obstacle boxes (the UAV sphere, the tether's depth
  in them), compiled or in plain floats for a small scene;
- ``catenary``: what the sensors see of a sagging span; ``camera``: the yaw and gimbal;
- ``pace``: simulated time against wall time when time-scaled; ``scenes``: obstacle scenes;
- ``vehicle``: ``SimVehicle``, the ``Vehicle`` protocol over a world.
"""

from hal.sim.vehicle import SimVehicle
from hal.sim.world import Fault, FaultKind, SimConfig, SimWorld

__all__ = ["Fault", "FaultKind", "SimConfig", "SimVehicle", "SimWorld"]
