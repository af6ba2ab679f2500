# The paper's Table 7, experiment 1. Its second row lists a cylinder (height 0.2, radius
# 0.1) and a sphere radius (0.06) at the same centre; both are kept (the sphere lies inside
# the cylinder, so the pair is the cylinder).
name: paper-exp1
obstacles:
  - {type: sphere,   center: [0.25, 0.00, 0.40], radius: 0.1}
  - {type: cylinder, center: [0.40, 0.30, 0.13], radius: 0.1, height: 0.2}
  - {type: sphere,   center: [0.40, 0.30, 0.13], radius: 0.06}
start: {position: [0.461, 0.114, 0.064]}
goal:  {position: [0.130, 0.373, 0.139]}
# arm5 (ours, not the paper's arm) reaches the start point only within 0.94 mm of the sphere
# at (0.25, 0, 0.40), in every inverse-kinematics solution: this scene cannot keep the
# default 1 cm margin and keeps 0.5 mm.
options: {margin: 0.0005}
