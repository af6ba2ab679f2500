"""Path planning on the scene's CSpace: Step 1 start/goal (ik), Step 2 joints 1-3 (astar),
Step 3 joints 4-5 (wrist), exact validation (validate), and the RRT baseline (rrt)."""
