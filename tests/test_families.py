"""Benchmark scene families: seeded, scaled to the arm's reach, start and goal free by an
independent check (python-fcl on the shipped arm's primitives)."""

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from armdb.cli import main
from armdb.errors import SceneError
from armdb.experiments.scenegen import CLEARANCE_M, arm_scale, generate
from armdb.scene import load_scene, parse_scene
from armdb.scene.families import FAMILIES, Scale, family_name, layout

from oracle import arm_hits, distance, link_objects, obstacle_object


def test_same_seed_same_scenes_other_seed_others(robot):
    a = generate(robot, ["bookshelf_small", "cage"], 2, seed=3)
    b = generate(robot, ["cage", "bookshelf_small"], 2, seed=3)    # order of families does not matter
    c = generate(robot, ["bookshelf_small"], 2, seed=4)
    assert a["bookshelf_small"] == b["bookshelf_small"] and a["cage"] == b["cage"]
    assert a["bookshelf_small"] != c["bookshelf_small"]


@pytest.mark.parametrize("family", FAMILIES)
def test_start_and_goal_free_by_fcl(robot, family):
    """Every family fits the shipped arm; python-fcl finds start and goal clear of every
    obstacle by at least the generator's clearance (less a rounding hair), and above the floor."""
    for data in generate(robot, [family], 3, seed=0)[family]:
        scene = parse_scene(data)
        assert len(scene.obstacles) >= 4
        obs = [obstacle_object(o) for o in scene.obstacles]
        for ep in (scene.start, scene.goal):
            q = ep.joints_rad
            assert robot.within_limits(q)
            assert not arm_hits(robot, q, scene.obstacles)
            d = min(distance(a, b) for _, a in link_objects(robot, q) for b in obs)
            assert d >= CLEARANCE_M - 1e-3
            assert robot.fk(q)[1:, 2, 3].min() >= 0.0
        assert np.linalg.norm(robot.tcp(scene.start.joints_rad) - robot.tcp(scene.goal.joints_rad)) > 0.1


def test_layout_scales_with_the_reach():
    """The same draw for an arm of half the reach: every length halves about the shoulder."""
    s1, s2 = Scale(1.0, np.array([0.0, 0.0, 0.3])), Scale(0.5, np.array([0.0, 0.0, 0.15]))
    for fam in FAMILIES:
        a, b = layout(fam, s1, np.random.default_rng(7)), layout(fam, s2, np.random.default_rng(7))
        assert len(a.obstacles) == len(b.obstacles)
        for oa, ob in zip(a.obstacles, b.obstacles):
            assert oa["type"] == ob["type"]
            np.testing.assert_allclose(np.array(ob["center"]), 0.5 * np.array(oa["center"]), atol=2e-4)
            for k in ("size", "radius", "height"):
                if k in oa:
                    np.testing.assert_allclose(ob[k], 0.5 * np.array(oa[k]), atol=2e-4)
        np.testing.assert_allclose(b.goal_region[0], 0.5 * a.goal_region[0], atol=1e-9)


def test_reach_is_the_arms(robot):
    """The shipped arm's reach from its shoulder: links 0.40 + 0.40 + 0.07 m and the 0.13 m
    TCP offset (README), stretched; the random sample comes within 2 % of it."""
    s = arm_scale(robot)
    np.testing.assert_allclose(s.shoulder, [0.0, 0.0, 0.26], atol=1e-9)
    assert 0.98 * 1.0 <= s.reach <= 1.0 + 1e-9
    # furniture within the reach: every obstacle centre between 0.15 and 1.3 reaches from the shoulder axis
    for fam, scenes in generate(robot, ["table_pick", "bookshelf_tall"], 2, seed=1).items():
        for data in scenes:
            c = np.array([o["center"] for o in data["obstacles"]])
            r = np.hypot(c[:, 0], c[:, 1])
            assert r.min() > 0.15 * s.reach and r.max() < 1.3 * s.reach


def test_cli_writes_loadable_scenes(tmp_path):
    r = CliRunner().invoke(main, ["scenes", "generate", "--family", "shelf", "--count", "2", "--seed", "0",
                                  "--out", str(tmp_path / "s")])
    assert r.exit_code == 0, r.output
    files = sorted((tmp_path / "s").glob("*.yaml"))
    assert [f.name for f in files] == ["bookshelf_small-000.yaml", "bookshelf_small-001.yaml"]
    for f in files:
        sc = load_scene(f)
        assert sc.name == f.stem and sc.start.joints_rad is not None
        assert yaml.safe_load(f.read_text())["name"] == f.stem


def test_unknown_family_is_one_line_error(tmp_path):
    r = CliRunner().invoke(main, ["scenes", "generate", "--family", "kitchen", "--out", str(tmp_path / "s")])
    assert r.exit_code == 2 and "error: --family must be one of" in r.output
    assert not (tmp_path / "s").exists()
    with pytest.raises(SceneError):
        family_name("kitchen")
