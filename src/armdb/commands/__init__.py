"""CLI commands, one module each. ``register`` adds every command to the group."""


def register(group):
    import importlib
    for mod in ("build", "query", "compare", "verify", "show", "table7", "bench", "scenes"):
        try:
            m = importlib.import_module(f"{__name__}.{mod}")
        except ModuleNotFoundError as e:
            if e.name == f"{__name__}.{mod}":
                continue          # command not written yet
            raise
        for cmd in getattr(m, "COMMANDS", ()):
            group.add_command(cmd)
