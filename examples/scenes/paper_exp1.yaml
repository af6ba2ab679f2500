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
