# A moveit_msgs/MotionPlanRequest (trimmed): joint-space start and goal of the shipped arm.
motion_plan_request:
  group_name: arm
  num_planning_attempts: 1
  allowed_planning_time: 5.0
  start_state:
    joint_state:
      name: [joint1, joint2, joint3, joint4, joint5, tool_joint]
      position: [-1.0, 0.5, 0.4, 0.0, 0.0, 0.0]
  goal_constraints:
    - name: goal
      joint_constraints:
        - {joint_name: joint1, position: 1.0, tolerance_above: 0.0001, tolerance_below: 0.0001, weight: 1.0}
        - {joint_name: joint2, position: 0.5, tolerance_above: 0.0001, tolerance_below: 0.0001, weight: 1.0}
        - {joint_name: joint3, position: 0.4, tolerance_above: 0.0001, tolerance_below: 0.0001, weight: 1.0}
        - {joint_name: joint4, position: 0.0, tolerance_above: 0.0001, tolerance_below: 0.0001, weight: 1.0}
        - {joint_name: joint5, position: 0.0, tolerance_above: 0.0001, tolerance_below: 0.0001, weight: 1.0}
