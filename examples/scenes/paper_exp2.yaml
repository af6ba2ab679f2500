# The paper's Table 7, experiment 2: three cubes (a cube's length is its edge).
name: paper-exp2
obstacles:
  - {type: box, center: [0.47, 0.20, 0.13], size: 0.2}
  - {type: box, center: [0.30, 0.15, 0.48], size: 0.1}
  - {type: box, center: [0.24, 0.02, 0.45], size: 0.1}
start: {position: [0.461, 0.010, 0.053]}
goal:  {position: [0.140, 0.440, 0.060]}
