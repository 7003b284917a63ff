"""The pure planning core: maps, geometry, both planners and their plans. No I/O, no clock.

A room per job (``docs/architecture.md`` draws them):
- the map: ``grid`` (occupancy, rasterisation, box edges), ``inflation`` (the UAV's
  C-space: inflation and margins), ``boxes`` (voxels merged into boxes),
  ``bits`` (one bit per voxel: a large map's C-space, read by the same kernels);
- segment and tether geometry: ``collision`` (the exact voxel walk and its numpy form),
  ``confined`` (the contact walk's sweep and ObstacleConfined kernels), ``confined_numpy``
  (their numpy forms and the choice between them), ``segments``, ``kinematics``,
  ``catenary``, ``tether_checks``;
- the roadmap: ``prm``, ``roadmap``, ``knn``, ``validity`` (state and motion checks);
- the planners: ``straight`` with ``raycast`` (the paper's ray casting), ``contact``
  (Algorithm 1), ``retrace``, ``viewpoint``; reachability: ``reach``, ``reach_contact``;
- plans and their checks: ``plan``, ``problem_check``, ``plan_check``, ``errors``;
- compiling: ``jit`` (lazy kernels, small-map forms), ``kernel_cache``, ``warmup``.
"""
