"""Command-line options shared by the commands, grouped into the objects they configure:
``--db/--step/--voxel`` -> pipeline.DatabaseSource, ``--out/--csv/--path-out/--plots`` ->
pipeline.Outputs, ``--option KEY=VALUE`` and the trajectory flags -> scene-option
overrides, ``--planner`` from armdb.plan.registry. The planner choices, their help and the
option table are read when a command needs them, so that ``armdb --help`` stays fast."""

from __future__ import annotations

import functools
import textwrap
from dataclasses import dataclass

import click

from ..errors import ArmdbError


def grouped(name: str, build, *options):
    """A click decorator: the values of ``options`` (click.option decorators) reach the
    command as one argument ``name`` = ``build(**values)``."""
    def decorate(f):
        dests: list[str] = []

        @functools.wraps(f)
        def command(*args, **kwargs):
            kwargs[name] = build(**{d: kwargs.pop(d) for d in dests})
            return f(*args, **kwargs)
        for opt in reversed(options):
            command = opt(command)
            dests.append(command.__click_params__[-1].name)
        return command
    return decorate


class _LazyHelpOption(click.Option):
    """An option whose help text comes from a function, called when help is shown."""

    def __init__(self, *args, lazy_help=None, **kwargs):
        super().__init__(*args, **kwargs)
        self._lazy_help = lazy_help

    def get_help_record(self, ctx):
        if self._lazy_help is not None:
            self.help = self._lazy_help()
        return super().get_help_record(ctx)


class PlannerChoice(click.Choice):
    """click.Choice over the registry's planner names."""

    def __init__(self):
        super().__init__(())

    @property
    def choices(self):
        from ..plan.registry import names
        return names()

    @choices.setter
    def choices(self, _value):
        pass


def _planner_help() -> str:
    from ..plan.registry import DEFAULT, help_text
    return f"{help_text()} Default: {DEFAULT}."


def _planners_help() -> str:
    from ..plan.registry import DEFAULT, PAPER_BASELINE, names
    return (f"Comma-separated among {', '.join(names())} (see `armdb query --help`). "
            f"Default: {DEFAULT},{PAPER_BASELINE} (the paper's Table 6).")


def planner_option(f):
    return click.option("--planner", type=PlannerChoice(), default=None, show_default=False, cls=_LazyHelpOption,
                        lazy_help=_planner_help)(f)


def planners_option(f):
    return click.option("--planners", default=None, metavar="LIST", show_default=False, cls=_LazyHelpOption,
                        lazy_help=_planners_help)(f)


def parse_planners(value: str | None) -> tuple[str, ...]:
    """``--planners a,b``: distinct registered names, each available."""
    from ..plan import registry
    if value is None:
        return (registry.DEFAULT, registry.PAPER_BASELINE)
    names = [x.strip() for x in value.split(",") if x.strip()]
    bad = [x for x in names if x not in registry.PLANNERS]
    if bad or not names or len(set(names)) != len(names):
        raise ArmdbError(f"--planners {value}: give distinct names among {', '.join(registry.names())}")
    for x in names:
        registry.get(x, "--planners:")
    return tuple(names)


def _database(db_path, step, voxel):
    from ..pipeline import DatabaseSource
    return DatabaseSource(db=db_path, step_deg=step, voxel_mm=voxel, progress=True)


def database_options(f):
    """--db, --step, --voxel -> ``database`` (pipeline.DatabaseSource)."""
    return grouped(
        "database", _database,
        click.option("--db", "db_path", type=click.Path(dir_okay=False), default=None,
                     help="Database file. Default: the per-user cache for --step/--voxel, built on first use."),
        click.option("--step", type=float, default=20.0, help="Joint grid step (deg) of the default database."),
        click.option("--voxel", type=float, default=20.0, help="Voxel edge (mm) of the default database."),
    )(f)


def _outputs(out_path, csv_path, path_out, plots_dir):
    from ..pipeline import Outputs
    return Outputs(trajectory=out_path, csv=csv_path, path=path_out, plots=plots_dir)


def output_options(f):
    """--out, --csv, --path-out, --plots -> ``outputs`` (pipeline.Outputs)."""
    return grouped(
        "outputs", _outputs,
        click.option("--out", "out_path", type=click.Path(dir_okay=False), default=None,
                     help="Write the trajectory (format armdb.trajectory/1: samples every <= 5 ms, waypoints, "
                          "scene, URDF, metrics) as JSON."),
        click.option("--csv", "csv_path", type=click.Path(dir_okay=False), default=None,
                     help="Write the trajectory's samples (t, q, qd, qdd, qddd, tau) as CSV."),
        click.option("--path-out", "path_out", type=click.Path(dir_okay=False), default=None,
                     help="Write the discrete path (format armdb.path/1: waypoints, grid path, stage timings, "
                          "check count, TCP path length) as JSON."),
        click.option("--plots", "plots_dir", type=click.Path(file_okay=False), default=None,
                     help="Write the trajectory figures (fit, objectives, acceleration, jerk) and scene.png "
                          "(arm, obstacles, end-effector path) into this directory."),
    )(f)


# -- scene-option overrides ------------------------------------------------------------------

OPTION_HELP = ("Override a scene option, e.g. --option e2=4 --option margin=0.01 (repeatable; the value is "
               "YAML). `armdb query --list-options` lists them.")


@dataclass(frozen=True)
class Overrides:
    """Scene-option overrides from the command line; ``flags``: the trajectory flags given."""

    options: dict
    flags: tuple = ()


def parse_option_flags(values, allowed=None) -> dict:
    """Scene-option overrides from repeated ``--option KEY=VALUE`` flags. VALUE is read as
    YAML (``0.02``, ``true``, ``[jerk, energy]``, ``null``) and checked like the scene
    file's value; allowed: the option names the command uses (others are errors)."""
    import yaml
    from ..settings import check_option
    out = {}
    for raw in values or ():
        key, eq, text = raw.partition("=")
        key = key.strip()
        if not eq or not key:
            raise ArmdbError(f"--option {raw}: expected KEY=VALUE (armdb query --list-options lists the keys)")
        try:
            value = yaml.safe_load(text) if text.strip() else None
        except yaml.YAMLError:
            raise ArmdbError(f"--option {raw}: the value is not valid YAML") from None
        out[key] = check_option(key, value, label=f"--option {raw}")
        if allowed is not None and key not in allowed:
            raise ArmdbError(f"--option {raw}: {key} has no effect here (it sets the trajectory stage)")
    return out


def _objectives(value):
    if value is None:
        return None
    return [x.strip() for x in value.split(",") if x.strip()]


def flag_options(no_optimize: bool, duration, objectives) -> dict:
    """Scene-option overrides from the trajectory flags, checked like scene options (a bad
    value is an error naming the flag)."""
    from ..settings import check_option
    out = {}
    for flag, name, value in (("--no-optimize", "optimize", False if no_optimize else None),
                              ("--duration", "duration", duration),
                              ("--objectives", "objectives", _objectives(objectives))):
        if value is not None:
            raw = objectives if name == "objectives" else value
            out[name] = check_option(name, value, label=f"{flag} {raw}")
    return out


def _overrides(option_flags, no_optimize, duration, objectives):
    given = tuple(f for f, v in (("--no-optimize", no_optimize), ("--duration", duration),
                                 ("--objectives", objectives)) if v)
    return Overrides({**parse_option_flags(option_flags), **flag_options(no_optimize, duration, objectives)}, given)


def override_options(f):
    """--option and the trajectory flags -> ``overrides`` (Overrides)."""
    return grouped(
        "overrides", _overrides,
        click.option("--option", "option_flags", multiple=True, metavar="KEY=VALUE", help=OPTION_HELP),
        click.option("--no-optimize", is_flag=True, default=False,
                     help="Keep the chord-length knot allocation (no NSGA-II). Scene option: optimize."),
        click.option("--duration", type=float, default=None,
                     help="Trajectory duration in seconds. Default: 1.2 x the shortest chord-length duration "
                          "within the limits. Scene option: duration."),
        click.option("--objectives", default=None, metavar="LIST",
                     help="NSGA-II objectives, comma-separated among jerk, energy, time, work "
                          "(e.g. time,jerk,energy). Default: jerk,energy. Scene option: objectives."),
    )(f)


def _default_text(spec) -> str:
    d = spec.default
    return ",".join(d) if isinstance(d, tuple) else ("none" if d is None else str(d).lower() if isinstance(d, bool)
                                                     else str(d))


def format_options() -> str:
    """Every scene option with its default and meaning, one per line (from the settings
    classes' fields, armdb.settings)."""
    from ..settings import OPTION_SPECS
    return "\n".join(textwrap.fill(f"{name} (default {_default_text(spec)}): {spec.doc}", 100,
                                   subsequent_indent="    ") for name, spec in OPTION_SPECS.items())


def options_markdown() -> str:
    """The scene options as a Markdown table: key, default, the settings fields it sets,
    meaning (docs/architecture.md holds it; ``scripts/options_table`` prints it)."""
    from dataclasses import fields
    from ..settings import OPTION_SPECS, STAGES
    read_as: dict[str, list[str]] = {}
    for cls in STAGES:
        for f in fields(cls):
            if "option" in f.metadata:
                read_as.setdefault(f.metadata["option"].key, []).append(f"`{cls.__name__}.{f.name}`")
    rows = ["| option | default | values | settings field | meaning |", "|---|---|---|---|---|"]
    rows += [f"| `{k}` | {_default_text(s)} | {_values_text(s)} | {', '.join(read_as[k])} | {s.doc} |"
             for k, s in OPTION_SPECS.items()]
    return "\n".join(rows)


def _values_text(spec) -> str:
    """What a scene option accepts, from its kind and bounds."""
    if spec.kind == "bool":
        return "true, false"
    if spec.choices:
        return ("list of " if spec.kind == "str_list" else "") + ", ".join(spec.choices)
    lo = [f">= {spec.lo:g}"] if spec.lo is not None else []
    lo += [f"> {spec.gt:g}"] if spec.gt is not None else []
    hi = [f"<= {spec.hi:g}"] if spec.hi is not None else []
    kind = {"int": "integer", "float": "number", "int_or_none": "integer or null",
            "float_or_none": "number or null", "float_list_or_none": "list of numbers or null"}[spec.kind]
    return " ".join([kind] + lo + hi)


def _print_options(ctx, _param, value):
    if value and not ctx.resilient_parsing:
        click.echo(format_options())
        ctx.exit(0)


def list_options_option(f):
    return click.option("--list-options", is_flag=True, expose_value=False, is_eager=True, callback=_print_options,
                        help="Print every scene option (the scene file's `options:`) with its default, and exit.")(f)
