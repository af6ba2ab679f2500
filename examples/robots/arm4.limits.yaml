acceleration: [7.2, 7.2, 7.2, 7.2]
jerk: [8, 8, 8, 8]
