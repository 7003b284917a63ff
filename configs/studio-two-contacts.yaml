# Experiment set 3: two contacts. The middle goal needs one contact on a shaft edge, the final
# goal a second one on the next edge (the paper keeps both: obstacles stay confined).
# Lab's planner units: start (0.5, 0.5, 2), middle (9, 9.5, 5), goal (9.5, 0.5, 8). The first goal
# is a via point the lab's flight passed, (2.5, 5, 4.7): it keeps the route on the +y side of the
# shaft as flown, so the tether wraps two shaft edges on the way to the final goal.
name: studio-two-contacts
map: studio-map.yaml
tether: {origin: [0.05, 0.05, 0.05], max_length: 8.0}
vehicle: {radius: 0.2}
start: [0.165, 0.165, 0.66]
goals: [[0.835, 1.65, 1.56], [2.97, 3.135, 1.65], [3.135, 0.165, 2.64]]
acceptance_radius: 0.4
planner: {kind: contact, samples: 1000, seed: 0}
