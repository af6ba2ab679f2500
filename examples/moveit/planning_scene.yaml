# A moveit_msgs/PlanningScene as `ros2 topic echo /monitored_planning_scene` prints it
# (trimmed): a table top and a post on it. Plan with
#   armdb query examples/moveit/motion_plan_request.yaml --scene examples/moveit/planning_scene.yaml
name: table_and_post
robot_model_name: arm5
is_diff: false
world:
  collision_objects:
    - header: {frame_id: base_link}
      id: table
      pose:
        position: {x: 0.0, y: 0.0, z: 0.0}
        orientation: {x: 0.0, y: 0.0, z: 0.0, w: 1.0}
      primitives:
        - type: 1                      # BOX: x, y, z
          dimensions: [0.30, 0.50, 0.02]
      primitive_poses:
        - position: {x: 0.35, y: 0.0, z: 0.03}
          orientation: {x: 0.0, y: 0.0, z: 0.0998, w: 0.9950}   # 11.5 deg about z
      operation: 0
    - header: {frame_id: base_link}
      id: post
      primitives:
        - type: 3                      # CYLINDER: height, radius
          dimensions: [0.25, 0.03]
      primitive_poses:
        - position: {x: 0.30, y: 0.05, z: 0.165}
          orientation: {x: 0.0, y: 0.0, z: 0.0, w: 1.0}
      operation: 0
