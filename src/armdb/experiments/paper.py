"""Reference data from the paper, shared by benches and tests.

TABLE4_DEG: the discrete path found by the 3-2 split search (paper Table 4), degrees,
            columns q1..q5, as printed.
TABLE4_CORRECTED_DEG: the same with row 15 read as (50 -40 -20 -20 -20); TABLE4_NOTE says why.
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

# Row 15 as printed, (90 -40 -20 -20 -20), sends q1 90 -> 50 -> 90 -> 50 over rows 12-16 and
# changes two of joints 1-3 at once on both of its edges, where every other edge between grid
# points changes one (A*'s axis moves, straight runs merged; the last edge goes to the exact
# goal, off the grid). With q1 = 50 rows 14 -> 15 -> 16 move
# q2 then q3 alone, and rows 14-16 become exactly the RRT path's rows 18-20 in Table 5
# ((50 -20 -20), (50 -40 -20), (50 -40 0)), which passes the same obstacles.
TABLE4_ROW15 = 15
TABLE4_CORRECTED_DEG = TABLE4_DEG.copy()
TABLE4_CORRECTED_DEG[TABLE4_ROW15 - 1, 0] = 50.0
TABLE4_CORRECTED_DEG.setflags(write=False)
TABLE4_NOTE = ("paper Table 4 row 15 reads q1 = 90 between two 50s (90 -> 50 -> 90 -> 50), likely a misprint; "
               "corrected: row 15 = (50 -40 -20 -20 -20), which makes rows 14-16 the RRT path's rows 18-20 (Table 5)")

TABLE1 = {
    "velocity": np.full(5, 1.7 * math.pi),          # rad/s
    "acceleration": np.full(5, 2.3 * math.pi),      # rad/s^2
    "jerk": np.full(5, 8.0),                        # rad/s^3
    "effort": np.array([45.65, 45.65, 45.65, 20.42, 20.42]),  # N m
}

PAPER_ACC_REDUCTION_PCT = np.array([5.1, 52.5, 36.3, 20.2, 76.6])
PAPER_JERK_REDUCTION_PCT = np.array([18.2, 55.6, 25.9, 37.4, 75.3])


def table4_rad(corrected: bool = False) -> np.ndarray:
    return np.radians(TABLE4_CORRECTED_DEG if corrected else TABLE4_DEG)
