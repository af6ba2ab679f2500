# The obstacle scene of the paper's Table 2 (path search example, Tables 3-5).
# Positions are the paper's; the arm is armdb's arm5, so joint values differ from Table 4.
name: paper-table2
obstacles:
  - {type: sphere,   center: [0.25, 0.15, 0.25], radius: 0.05}
  - {type: sphere,   center: [0.16, 0.30, 0.40], radius: 0.06}
  - {type: box,      center: [0.30, 0.10, 0.10], size: [0.1, 0.1, 0.1]}     # cube, edge 0.1
  - {type: cylinder, center: [0.35, 0.30, 0.20], radius: 0.05, height: 0.15}
start: {position: [0.460, 0.088, 0.076]}
goal:  {position: [0.200, 0.400, 0.100]}
