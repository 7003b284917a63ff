"""The in-process simulated world (``SimWorld``) and the ``SimVehicle`` backend over it."""
