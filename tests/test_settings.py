"""Typed stage settings (armdb.settings) and the stage clock (armdb.clock)."""

import math

import numpy as np
import pytest
from click.testing import CliRunner

from armdb.clock import StageClock
from armdb.errors import SceneError
from armdb.settings import (OPTION_SPECS, PLANNER_OPTIONS, STAGES, CheckSettings, RRTSettings, Settings,
                            SettingsError, SplitSettings, TrajectorySettings, option_specs)


def test_build_layers_later_wins_and_converts_degrees_once():
    s = Settings.build({"check_step_deg": 0.5, "e1": 3, "max_rounds": 7}, {"e1": 4.5, "margin": 0.02})
    assert s.split.e1 == 4.5 and s.split.e2 == 2.0 and s.check.margin_m == 0.02
    assert s.check.step_rad == math.pi / 360                      # 0.5 deg, by hand
    assert s.split.validation_rounds == 7 and s.rrt.validation_rounds == 7   # one key, both grid planners
    assert s.options["check_step_deg"] == 0.5 and s.options["e1"] == 4.5      # the file's units kept
    assert set(s.options) == set(OPTION_SPECS)
    assert s.get(SplitSettings) is s.split and s.get(TrajectorySettings) is s.trajectory
    assert Settings().check.step_rad == math.pi / 180 and Settings().trajectory == TrajectorySettings()


def test_trajectory_fields_from_their_scene_keys():
    t = Settings.build({"duration": 9, "dt": 0.004, "objectives": "jerk", "weights": [2], "repair_rounds": 1}).trajectory
    assert (t.duration_s, t.dt_s, t.objectives, t.weights, t.repair_rounds) == (9.0, 0.004, ("jerk",), (2.0,), 1)


def test_errors_name_the_scene_key():
    with pytest.raises(SceneError, match=r"^s.yaml: options.nope: unknown option \(known: .*e1"):
        Settings.build({"nope": 1}, where="s.yaml: options")
    with pytest.raises(SceneError, match=r"^s.yaml: options.check_step_deg: must be <= 1$"):
        Settings.build({"check_step_deg": 2}, where="s.yaml: options")
    with pytest.raises(SceneError, match=r"^s.yaml: options.weights: needs 3 numbers, one per objective"):
        Settings.build({"objectives": ["time", "jerk", "energy"]}, {"weights": [1, 1]}, where="s.yaml: options")


def test_build_reuses_the_checked_stages_of_equal_layers():
    a = Settings.build({"e1": 3, "objectives": ["jerk"]}, None)
    b = Settings.build({"e1": 3, "objectives": ["jerk"]}, None, where="other.yaml: options")
    assert a.split is b.split and a.trajectory is b.trajectory and a.options == b.options
    b.options["objectives"].append("energy")              # each build's options are its own
    b.options["e1"] = 9
    assert Settings.build({"e1": 3, "objectives": ["jerk"]}, None).options == a.options
    from armdb import settings
    settings._BUILT.clear()
    assert Settings.build({"e1": np.float64(5)}).split.e1 == 5.0     # numpy values: built, not kept
    assert not settings._BUILT


@pytest.mark.parametrize("first, then, differ", [
    ({"e1": 2}, {"e1": 3}, lambda s: s.split.e1 == 3.0),                                    # the value
    ({"e2": 3}, {"e1": 3}, lambda s: s.split.e1 == 3.0 and s.split.e2 == 2.0),              # the key
    ({"objectives": ["jerk"]}, {"objectives": ["energy"]}, lambda s: s.trajectory.objectives == ("energy",)),
    ({"margin": 0.0}, {"margin": -0.0}, lambda s: math.copysign(1, s.options["margin"]) == -1),   # float by repr
])
def test_build_cache_key_tells_apart_what_matters(first, then, differ):
    Settings.build(first)
    assert differ(Settings.build(then))


def test_build_cache_key_tells_apart_layers_and_types():
    Settings.build({"e1": 2}, {"e1": 3})
    assert Settings.build({"e1": 3}, {"e1": 2}).split.e1 == 2.0          # the layers' order
    Settings.build({"shortcut": True})
    with pytest.raises(SceneError, match="shortcut: must be true or false"):
        Settings.build({"shortcut": 1})                                  # 1 == True, but not a bool


def test_build_cache_is_bounded():
    from armdb import settings
    for k in range(settings.BUILD_CACHE_SIZE + 5):
        Settings.build({"max_rounds": k + 1})
    assert len(settings._BUILT) == settings.BUILD_CACHE_SIZE
    assert Settings.build({"max_rounds": 1}).split.validation_rounds == 1       # evicted, built again


def test_direct_construction_is_checked_in_the_fields_units():
    assert CheckSettings(step_rad=math.radians(1.0)).step_rad == math.radians(1.0)      # the bound itself
    with pytest.raises(SettingsError, match=r"^CheckSettings.step_rad: must be <= 0.0174533$"):
        CheckSettings(step_rad=0.02)
    with pytest.raises(SettingsError, match=r"^RRTSettings.move: must be one of axis, diagonal$"):
        RRTSettings(move="sideways")
    with pytest.raises(SettingsError, match=r"^SplitSettings.validation_rounds: must be an integer$"):
        SplitSettings(validation_rounds=2.5)
    assert TrajectorySettings(objectives=["time", "jerk"]).objectives == ("time", "jerk")   # normalised


def test_option_table_comes_from_the_fields():
    declared = [f.metadata["option"].key for cls in STAGES for f in cls.__dataclass_fields__.values()
                if "option" in f.metadata]
    assert list(OPTION_SPECS) == list(dict.fromkeys(declared)) and declared.count("max_rounds") == 2
    assert PLANNER_OPTIONS == set(OPTION_SPECS) - set(option_specs(TrajectorySettings))
    assert OPTION_SPECS["check_step_deg"].unit == "deg" and OPTION_SPECS["check_step_deg"].default == 1.0
    with pytest.raises(TypeError, match="declared twice"):
        from dataclasses import dataclass
        from armdb.settings import OptionSpec, option

        @dataclass(frozen=True)
        class Clash:
            a: int = option(OptionSpec("e1", "int", 1, "another e1"))
        option_specs(SplitSettings, Clash)


def test_list_options_lists_every_field_with_its_default():
    from armdb.cli import main
    r = CliRunner().invoke(main, ["query", "--list-options"])
    assert r.exit_code == 0, r.output
    rows = {line.split(" (default ")[0]: line for line in r.output.splitlines() if not line.startswith(" ")}
    assert list(rows) == list(OPTION_SPECS)
    assert rows["check_step_deg"].startswith("check_step_deg (default 1.0): ")
    assert rows["objectives"].startswith("objectives (default jerk,energy): ")
    assert rows["merge_runs"].startswith("merge_runs (default true): ")


class Counter:
    def __init__(self):
        self.n_checks = 0


def test_stage_clock_counts_time_and_checks_per_stage():
    c = Counter()
    clock = StageClock(c, stages=("a", "b"))
    with clock.stage("a"):
        c.n_checks += 5
    with clock.stage("c"):
        c.n_checks += 2
    with clock.stage("a"):
        c.n_checks += 1
    clock.add("b", 0.25, 4)
    assert list(clock.seconds) == ["a", "b", "c"] and clock.checks == {"a": 6, "b": 4, "c": 2}
    assert clock.n_checks() == 12 and clock.n_checks(exclude=("b",)) == 8 and clock.seconds["b"] == 0.25
    outer = StageClock()
    outer.add("c", 1.0, 1)
    outer.merge(clock)
    assert outer.checks == {"c": 3, "a": 6, "b": 4} and outer.seconds["c"] >= 1.0
    total = clock.stop().total_s
    assert clock.timings()["total"] == total == clock.stop().total_s         # frozen by stop()
    with pytest.raises(ZeroDivisionError):
        with clock.stage("d"):
            c.n_checks += 3
            1 / 0
    assert clock.checks["d"] == 3                    # a failing stage is counted too


def test_settings_are_plain_frozen_structs():
    s = TrajectorySettings()
    with pytest.raises(Exception):
        s.pop_size = 3
    assert np.isclose(Settings.build({"check_step_deg": 0.25}).with_options(margin=0.01).check.step_rad,
                      np.radians(0.25))


def test_the_architecture_document_lists_the_current_options():
    from pathlib import Path
    from armdb.commands.options import options_markdown
    root = Path(__file__).resolve().parent.parent
    doc = (root / "docs" / "architecture.md").read_text()
    assert options_markdown() in doc, "docs/architecture.md: paste the output of scripts/options_table"
    assert "docs/architecture.md" in (root / "README.md").read_text()
