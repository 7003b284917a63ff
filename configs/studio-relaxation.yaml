# Experiment set 2: one contact, then relaxation. The middle goal behind the shaft needs the
# tether to wrap a shaft edge; the final goal is in straight view of the reel again.
# Lab's planner units: start (0.5, 0.5, 2), middle (9, 9.5, 7), goal (0.5, 9.5, 6). The first goal
# is a via point the lab's flight passed, (2.5, 5, 4.7): it keeps the route on the +y side of the
# shaft as flown, so the contact pattern is set by the route and not by the PRM's seed.
name: studio-relaxation
map: studio-map.yaml
tether: {origin: [0.05, 0.05, 0.05], max_length: 8.0}
vehicle: {radius: 0.2}
start: [0.165, 0.165, 0.66]
goals: [[0.835, 1.65, 1.56], [2.97, 3.135, 2.31], [0.165, 3.135, 1.98]]
acceptance_radius: 0.4
planner: {kind: contact, samples: 1000, seed: 0}
