# Limits the URDF cannot express (paper Table 1), per joint, SI units.
acceleration: [7.225663103256524, 7.225663103256524, 7.225663103256524, 7.225663103256524, 7.225663103256524]  # 2.3*pi rad/s^2
jerk: [8.0, 8.0, 8.0, 8.0, 8.0]  # rad/s^3
