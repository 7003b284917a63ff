# Experiment set 1 of the paper: straight tether (reachable-space reduction by ray casting).
# Start and goal are the lab's (2, 8.5, 5) and (8.5, 2, 5) planner units; the direct path
# runs behind the shaft, where a straight tether cannot go, so the planner goes round in front.
name: studio-raycast
map: studio-map.yaml
tether: {origin: [0.05, 0.05, 0.05], max_length: 8.0}
vehicle: {radius: 0.2}
start: [0.66, 2.805, 1.65]
goals: [[2.805, 0.66, 1.65]]
acceptance_radius: 0.4
planner: {kind: raycast, samples: 1000, seed: 0}
