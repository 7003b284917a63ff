"""The in-process simulated world (``SimWorld``) and the ``SimVehicle`` backend over it."""

from hal.sim.vehicle import SimVehicle
from hal.sim.world import Fault, FaultKind, SimConfig, SimWorld

__all__ = ["Fault", "FaultKind", "SimConfig", "SimVehicle", "SimWorld"]
