"""Reference data from the paper, shared by benches and tests.

TABLE4_DEG: the discrete path found by the 3-2 split search (paper Table 4), degrees,
            columns q1..q5.
TABLE1: motion constraints per joint (paper Table 1), SI units.
PAPER_ACC_REDUCTION_PCT / PAPER_JERK_REDUCTION_PCT: the per-joint peak reductions the
            paper reports after NSGA-II (section "Trajectory optimization").
"""

from __future__ import annotations

import math

import numpy as np

TABLE4_DEG = np.array([
    (-5, 0, 0, 0, 0),
    (-10, 0, 0, 0, 0),
    (-30, 0, 0, -20, -20),
    (-30, 20, 0, -20, -20),
    (-30, 40, 0, -20, -20),
    (-30, 60, 0, -20, -20),
    (-10, 60, 0, -20, -20),
    (10, 60, 0, -20, -20),
    (10, 60, -20, -20, -20),
    (50, 60, -20, -20, -20),
    (50, 40, -20, -20, -20),
    (90, 40, -20, -20, -20),
    (90, -20, -20, -20, -20),
    (50, -20, -20, -20, -20),
    (90, -40, -20, -20, -20),
    (50, -40, 0, -20, -20),
    (30, -40, 0, -20, -20),
    (30, -40, 20, -20, -20),
    (30, -30, 10, -15, -20),
], dtype=np.float64)
TABLE4_DEG.setflags(write=False)

TABLE1 = {
    "velocity": np.full(5, 1.7 * math.pi),          # rad/s
    "acceleration": np.full(5, 2.3 * math.pi),      # rad/s^2
    "jerk": np.full(5, 8.0),                        # rad/s^3
    "effort": np.array([45.65, 45.65, 45.65, 20.42, 20.42]),  # N m
}

PAPER_ACC_REDUCTION_PCT = np.array([5.1, 52.5, 36.3, 20.2, 76.6])
PAPER_JERK_REDUCTION_PCT = np.array([18.2, 55.6, 25.9, 37.4, 75.3])


def table4_rad() -> np.ndarray:
    return np.radians(TABLE4_DEG)
