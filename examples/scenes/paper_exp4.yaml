# The paper's Table 7, experiment 4.
name: paper-exp4
obstacles:
  - {type: box,      center: [0.47, 0.20, 0.13], size: 0.1}
  - {type: box,      center: [0.30, 0.10, 0.08], size: 0.1}
  - {type: cylinder, center: [0.05, 0.15, 0.13], radius: 0.08, height: 0.2}
  - {type: sphere,   center: [0.40, 0.15, 0.40], radius: 0.1}
  - {type: sphere,   center: [0.25, 0.20, 0.40], radius: 0.1}
start: {position: [0.461, 0.516, 0.296]}
goal:  {position: [0.461, 0.114, 0.064]}
