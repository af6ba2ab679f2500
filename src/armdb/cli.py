"""The ``armdb`` command group. Each command lives in the module that owns its work;
this file only wires them together and turns ArmdbError into ``error: ...`` and exit 2."""

from __future__ import annotations

import sys

import click

from . import __version__
from .errors import ArmdbError


class _Group(click.Group):
    """The command group: each command's module is imported when it is asked for."""

    def list_commands(self, ctx):
        from .commands import MODULES
        return sorted(set(self.commands) | set(MODULES))

    def get_command(self, ctx, name):
        if name not in self.commands:
            from .commands import load
            for cmd in load(name):
                self.add_command(cmd)
        return self.commands.get(name)

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except ArmdbError as e:
            msg = " ".join(str(e).split())          # one line, whatever the message holds
            click.echo(f"error: {msg}", err=True)
            sys.exit(2)
        except KeyboardInterrupt as e:       # errors.Interrupted says which signal and what was kept
            msg = " ".join(str(e).split()) or "interrupted"
            click.echo(f"error: {msg}", err=True)
            sys.exit(2)


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"], "show_default": True})
@click.version_option(__version__, prog_name="armdb")
def main():
    """Plan obstacle-avoiding, smooth trajectories for serial arms (two-stage grid method).

    Offline: `armdb build` makes the collision database. Online: `armdb query scene.yaml`
    plans a path and trajectory. `armdb verify` and `armdb show` check and display it.
    """

