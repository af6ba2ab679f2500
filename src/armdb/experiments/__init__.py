"""Experiments and paper reproductions, above the library: Table 6 (compare), Fig. 7
(schemes), Table 7 (table7), the trajectory benchmark (traj_bench), the paper's numbers
(paper)."""
