# The reference paper's motion-capture studio (Xiao et al., "Motion Planning for a UAV with a
# Straight or Kinked Tether"): a 3.3 x 3.3 x 2.97 m room as a 10 x 10 x 10 grid of
# 0.33 x 0.33 x 0.297 m cells, with the cardboard shaft in the middle.
# Where the shaft is comes from the lab's real plans (fotokite-iros2018/waypoints): the tether
# reel sits at the grid corner and every planned contact point lies just outside a vertical edge
# of grid cell (4, 4); every straight-tether waypoint of those plans sees the reel past it.
name: studio
resolution: [0.33, 0.33, 0.297]
bounds: {min: [0.0, 0.0, 0.0], max: [3.3, 3.3, 2.97]}
obstacles:
  - name: cardboard shaft
    box: {min: [1.32, 1.32, 0.0], max: [1.65, 1.65, 2.97]}
