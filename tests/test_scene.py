"""Scene files: parsing, one-line errors naming the field, checks that need the robot."""


import numpy as np
import pytest

from armdb.errors import SceneError
from armdb.scene import check_scene, load_scene, overlaps_base, parse_scene, Obstacle
from armdb.settings import OPTION_SPECS, resolve_options


def good():
    return {
        "name": "t",
        "obstacles": [
            {"type": "sphere", "center": [0.25, 0.15, 0.25], "radius": 0.05},
            {"type": "box", "center": [0.3, 0.1, 0.1], "size": [0.1, 0.2, 0.3]},
            {"type": "cylinder", "center": [0.35, 0.3, 0.2], "radius": 0.05, "height": 0.15},
            {"type": "box", "center": [0.3, -0.3, 0.1], "size": 0.1},
        ],
        "start": {"position": [0.46, 0.088, 0.076]},
        "goal": {"joints_deg": [30, -40, 20, -20, -20]},
        "options": {"e1": 2, "qnum_std": 50},
    }


def test_parse_good_scene():
    s = parse_scene(good(), "s.yaml")
    assert [o.kind for o in s.obstacles] == ["sphere", "box", "cylinder", "box"]
    assert s.obstacles[0].radius == 0.05 and np.allclose(s.obstacles[1].size, [0.1, 0.2, 0.3])
    assert np.allclose(s.obstacles[3].size, [0.1, 0.1, 0.1])        # scalar size = cube
    assert s.obstacles[2].height == 0.15
    assert np.allclose(s.start.position, [0.46, 0.088, 0.076]) and s.start.joints_rad is None
    assert np.allclose(s.goal.joints_rad, np.radians([30, -40, 20, -20, -20]))
    assert s.options == {"e1": 2.0, "qnum_std": 50} and s.name == "t" and s.source == "s.yaml"


def _set(d, path, value):
    keys = path.split(".")
    for k in keys[:-1]:
        d = d[int(k)] if isinstance(d, list) else d[k]
    last = keys[-1]
    if value is KeyError:
        del d[last]
    elif isinstance(d, list):
        d[int(last)] = value
    else:
        d[last] = value


@pytest.mark.parametrize("path,value,expected", [
    ("obstacles.1.size", [0.1, -0.2, 0.3], "s.yaml: obstacles[1].size[1]: must be a positive finite number"),
    ("obstacles.0.radius", -1, "s.yaml: obstacles[0].radius: must be a positive finite number"),
    ("obstacles.0.radius", 0, "obstacles[0].radius: must be a positive finite number"),
    ("obstacles.0.radius", float("nan"), "obstacles[0].radius: must be a positive finite number"),
    ("obstacles.2.height", float("inf"), "obstacles[2].height: must be a positive finite number"),
    ("obstacles.0.radius", "big", "obstacles[0].radius: must be a positive finite number"),
    ("obstacles.0.radius", True, "obstacles[0].radius: must be a positive finite number"),
    ("obstacles.0.center", [0, 0], "obstacles[0].center: must be a list of 3 numbers"),
    ("obstacles.0.center", [0, float("nan"), 0], "obstacles[0].center[1]: must be a finite number"),
    ("obstacles.0.type", "cone", "obstacles[0].type: must be one of sphere, box, cylinder"),
    ("obstacles.0.colour", "red", "obstacles[0].colour: unknown key"),
    ("obstacles.2.height", KeyError, "obstacles[2].height: missing"),
    ("obstacles.1.radius", 0.1, "obstacles[1].radius: unknown key"),
    ("start", KeyError, "s.yaml: start: missing"),
    ("start.joints_deg", [0, 0, 0, 0, 0], "start: give exactly one of position (m) or joints_deg"),
    ("goal", {}, "goal: give exactly one of position"),
    ("start.position", [1, 2, float("inf")], "start.position[2]: must be a finite number"),
    ("goal.joints_deg", "zero", "goal.joints_deg: must be a list"),
    ("speed", 3, "s.yaml: speed: unknown key"),
    ("name", 3, "name: must be a string"),
    ("obstacles", {"a": 1}, "obstacles: must be a list"),
    ("options.e9", 1, "options.e9: unknown option"),
    ("options.e1", "x", "options.e1: must be a number"),
    ("options.e1", -1, "options.e1: must be >= 0"),
    ("options.qnum_std", 2.5, "options.qnum_std: must be an integer"),
    ("options.merge_runs", 1, "options.merge_runs: must be true or false"),
    ("options.rrt_step", "zigzag", "options.rrt_step: must be one of axis, diagonal"),
])
def test_parse_errors_name_the_field(path, value, expected):
    d = good()
    _set(d, path, value)
    with pytest.raises(SceneError) as e:
        parse_scene(d, "s.yaml")
    msg = str(e.value)
    assert expected in msg and "\n" not in msg


def test_top_level_must_be_mapping():
    with pytest.raises(SceneError, match="must be a mapping"):
        parse_scene([1, 2], "s.yaml")


def test_load_scene_files(tmp_path):
    import yaml
    p = tmp_path / "a.yaml"
    p.write_text(yaml.safe_dump(good()))
    assert len(load_scene(p).obstacles) == 4
    with pytest.raises(SceneError, match="cannot read scene file"):
        load_scene(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("obstacles: [\n  {type: sphere\n")
    with pytest.raises(SceneError, match=r"bad.yaml: not valid YAML at line"):
        load_scene(bad)
    nan = tmp_path / "nan.yaml"
    nan.write_text("start: {position: [.nan, 0, 0]}\ngoal: {position: [0.3, 0, 0.3]}\n")
    with pytest.raises(SceneError, match=r"nan.yaml: start.position\[0\]: must be a finite number"):
        load_scene(nan)


def test_options_defaults_and_overrides():
    o = resolve_options({"e1": 3}, {"e2": 0.5})
    assert o["e1"] == 3.0 and o["e2"] == 0.5 and o["qnum_std"] is None
    assert set(o) == set(OPTION_SPECS)
    with pytest.raises(SceneError, match="options.nope: unknown option"):
        resolve_options({"nope": 1})


def test_check_scene_joint_limits_and_count(robot):
    d = good()
    d["goal"] = {"joints_deg": [30, -40, 20, -20]}
    with pytest.raises(SceneError, match="goal.joints_deg: needs 5 joint angles, got 4"):
        check_scene(robot, parse_scene(d, "s.yaml"))
    d["goal"] = {"joints_deg": [30, -40, 150, -20, 0]}
    with pytest.raises(SceneError, match=r"goal.joints_deg\[2\]: 150 is outside the joint limits \[-140, 140\] deg"):
        check_scene(robot, parse_scene(d, "s.yaml"))
    check_scene(robot, parse_scene(good(), "s.yaml"))     # fine


def base_cylinder(robot):
    """(center, radius, height) of the shipped arm's base cylinder (z-aligned)."""
    g = [g for g in robot.geoms if g.body == 0][0]
    assert g.shape.kind == "cylinder" and abs(abs(g.pose[2, 2]) - 1) < 1e-12
    return g.pose[:3, 3].copy(), float(g.size[0]), float(g.size[1])


@pytest.mark.parametrize("ob,hit", [                                                  # base: r 0.07, top 0.1
    ({"type": "sphere", "center": [0.0, 0.0, 0.05], "radius": 0.01}, True),          # inside
    ({"type": "sphere", "center": [0.115, 0.0, 0.05], "radius": 0.05}, True),        # 0.065 from the axis
    ({"type": "sphere", "center": [0.125, 0.0, 0.05], "radius": 0.05}, False),       # 0.075 from the axis
    ({"type": "sphere", "center": [0.0, 0.0, 0.2], "radius": 0.05}, False),          # above the top (0.1)
    ({"type": "box", "center": [0.115, 0.0, 0.05], "size": 0.1}, True),
    ({"type": "box", "center": [0.13, 0.0, 0.05], "size": 0.1}, False),
    ({"type": "box", "center": [0.12, 0.12, 0.05], "size": 0.1}, False),              # corner 0.099 > 0.07
    ({"type": "cylinder", "center": [0.12, 0.0, 0.13], "radius": 0.06, "height": 0.2}, True),
    ({"type": "cylinder", "center": [0.05, 0.15, 0.13], "radius": 0.08, "height": 0.2}, False),  # exp4: 0.078
    ({"type": "cylinder", "center": [0.2, 0.0, 0.13], "radius": 0.1, "height": 0.2}, False),
])
def test_obstacles_overlapping_the_base(robot, ob, hit):
    d = good()
    d["obstacles"] = [ob]
    s = parse_scene(d, "s.yaml")
    if hit:
        with pytest.raises(SceneError, match=r"s.yaml: obstacles\[0\]: overlaps the robot's base"):
            check_scene(robot, s)
    else:
        check_scene(robot, s)


def _dense_points(ob, n=24):
    """Points filling the obstacle (independent reference for the overlap test)."""
    u = np.linspace(-1, 1, n)
    g = np.stack(np.meshgrid(u, u, u, indexing="ij"), axis=-1).reshape(-1, 3)
    if ob.kind == "sphere":
        p = g[np.linalg.norm(g, axis=1) <= 1] * ob.radius
    elif ob.kind == "box":
        p = g * np.asarray(ob.size) / 2
    else:
        p = g[np.hypot(g[:, 0], g[:, 1]) <= 1] * [ob.radius, ob.radius, ob.height / 2]
    return p + ob.center


def test_overlap_matches_dense_sampling(robot):
    c, R, H = base_cylinder(robot)
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(400):
        kind = ["sphere", "box", "cylinder"][rng.integers(3)]
        ctr = np.array([rng.uniform(-0.25, 0.25), rng.uniform(-0.25, 0.25), rng.uniform(-0.1, 0.25)])
        ob = Obstacle(kind, ctr, radius=rng.uniform(0.01, 0.1), size=rng.uniform(0.02, 0.2, 3),
                      height=rng.uniform(0.02, 0.2))
        p = _dense_points(ob)
        r_xy = np.hypot(p[:, 0] - c[0], p[:, 1] - c[1])
        dz = np.abs(p[:, 2] - c[2]) - H / 2
        # signed-ish distance of the samples to the cylinder; skip borderline cases
        inside = (r_xy <= R) & (dz <= 0)
        outside_d = np.hypot(np.maximum(r_xy - R, 0), np.maximum(dz, 0))
        if not inside.any() and outside_d.min() < 0.01:
            continue
        if inside.any() and (inside.sum() < 3):
            continue
        checked += 1
        assert overlaps_base(robot, ob) == bool(inside.any()), (ob, inside.sum())
    assert checked > 200


def test_stage_options_are_known_without_importing_the_stage():
    """A scene file may set trajectory options although only armdb.scene was imported."""
    import subprocess
    import sys
    code = ("from armdb.scene import parse_scene\n"
            "s = parse_scene({'start': {'position': [0.3, 0, 0.3]}, 'goal': {'position': [0.3, 0.1, 0.3]},\n"
            "                 'options': {'pop_size': 20, 'objectives': ['time', 'jerk'], 'duration': None}})\n"
            "print(sorted(s.options.items()))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[('duration', None), ('objectives', ['time', 'jerk']), ('pop_size', 20)]"


def test_trajectory_option_kinds():
    from armdb.errors import SceneError
    from armdb.settings import check_option
    assert check_option("objectives", "jerk") == ["jerk"]
    assert check_option("weights", [1, 2]) == [1.0, 2.0] and check_option("weights", None) is None
    for name, value, msg in (("objectives", [], "distinct names"), ("objectives", ["jerk", 3], "distinct names"),
                             ("weights", [1, -1], "must be >= 0"), ("weights", "1", "list of numbers"),
                             ("duration", 0, "must be > 0"), ("duration", True, "must be a number")):
        with pytest.raises(SceneError, match=f"options.{name}: .*{msg}"):
            check_option(name, value)
    with pytest.raises(SceneError, match=r"^--duration -1: must be > 0$"):
        check_option("duration", -1, label="--duration -1")


def _dist_and_inside(ob, p, m=0.0):
    """Hand-written distance from points p (N, 3) to an obstacle's shape, and whether they
    lie in it grown by m as Shape.grown defines it (boxes and cylinder lengths + 2 m)."""
    sh = ob.shape
    d = p - sh.pose[:3, 3]
    s = sh.size
    if sh.kind == "sphere":
        r = np.linalg.norm(d, axis=1)
        return np.maximum(r - s[0], 0), r <= s[0] + m
    if sh.kind == "box":
        h = s / 2
        return np.linalg.norm(np.maximum(np.abs(d) - h, 0), axis=1), np.all(np.abs(d) <= h + m, axis=1)
    rad = np.hypot(d[:, 0], d[:, 1])
    dist = np.hypot(np.maximum(rad - s[0], 0), np.maximum(np.abs(d[:, 2]) - s[1] / 2, 0))
    return dist, (rad <= s[0] + m) & (np.abs(d[:, 2]) <= s[1] / 2 + m)


def test_grown_obstacle_kept_for_its_margin_only():
    from armdb.scene import Obstacle, grown
    ob = Obstacle("box", np.array([0.3, -0.1, 0.2]), size=np.array([0.1, 0.04, 0.2]), margin=0.01)
    a = grown([ob], 0.02)[0]
    assert grown([ob], 0.02)[0] is a and a.margin == pytest.approx(0.03)
    assert np.allclose(a.shape.size, ob.shape.size + 0.04)
    b = grown([ob], 0.05)[0]                        # another margin: made anew
    assert b.margin == pytest.approx(0.06) and np.allclose(b.shape.size, ob.shape.size + 0.1)
    c = grown([ob], 0.02)[0]                        # only the last one is kept
    assert c is not a and c.margin == pytest.approx(0.03)


def test_grown_obstacles_contain_the_margin(rng):
    from armdb.scene import Obstacle, grown
    obs = [Obstacle("sphere", np.array([0.1, 0.2, 0.3]), radius=0.05),
           Obstacle("box", np.array([0.3, -0.1, 0.2]), size=np.array([0.1, 0.04, 0.2])),
           Obstacle("cylinder", np.array([-0.2, 0.1, 0.15]), radius=0.06, height=0.1)]
    m = 0.03
    g = grown(obs, m)
    assert grown(obs, 0.0) == tuple(obs)
    for o, og in zip(obs, g):
        p = o.center + rng.uniform(-0.15, 0.15, (40000, 3))
        d, _ = _dist_and_inside(o, p)
        _, inside = _dist_and_inside(og, p)        # grown body, no extra margin
        near = d <= m
        assert near.sum() > 1000 and inside[near].all()
        if o.kind == "sphere":                      # exactly the offset set
            assert np.array_equal(inside, near)
        assert og.kind == o.kind and np.array_equal(og.center, o.center)
