"""The configuration space: CSpace (the scene's blocked joint grid) and the exact checks
on the real geometry (Checker, on the model's compiled FCL chain)."""
