"""What the robot is: RobotModel from its URDF (robot), and its rigid-body dynamics."""
