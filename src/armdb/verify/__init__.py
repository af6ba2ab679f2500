"""Verification of a trajectory: MuJoCo simulation (sim) and its figures (plots)."""
