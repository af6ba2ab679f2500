"""CLI commands, one module each. ``MODULES`` names the module of every command; the CLI
imports a command's module when the command is run (or listed), so ``armdb query`` does
not import what ``armdb verify`` needs (MuJoCo) and the like."""

from __future__ import annotations

MODULES = {"build": "build", "info": "build", "query": "query", "compare": "compare", "verify": "verify",
           "show": "show", "experiments": "table7", "bench": "bench",
           "scenes": "scenes"}


def load(name: str) -> list:
    """The click commands of the module that holds command ``name`` (none for an unknown name)."""
    import importlib
    if name not in MODULES:
        return []
    return list(importlib.import_module(f"{__name__}.{MODULES[name]}").COMMANDS)

