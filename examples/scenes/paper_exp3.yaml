# The paper's Table 7, experiment 3.
name: paper-exp3
obstacles:
  - {type: cylinder, center: [0.25, 0.00, 0.08], radius: 0.08, height: 0.1}
  - {type: cylinder, center: [0.25, 0.18, 0.18], radius: 0.1, height: 0.3}
  - {type: box,      center: [0.47, 0.30, 0.105], size: 0.15}
  - {type: sphere,   center: [0.10, 0.25, 0.30], radius: 0.075}
start: {position: [0.461, 0.114, 0.064]}
goal:  {position: [0.127, 0.314, 0.061]}
