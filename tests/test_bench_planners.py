"""``armdb bench planners``: every returned path free by python-fcl (an oracle of its own,
beside the benchmark's pinocchio + coal check), the summary recomputed from the rows."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from armdb.cli import main
from armdb.experiments.planner_bench import run_bench
from armdb.experiments.scenegen import generate, write_scenes
from armdb.scene import load_scene
from armdb.verify.oracle import PathOracle

from oracle import arm_hits

pytest.importorskip("ompl")
pytest.importorskip("pinocchio")


@pytest.fixture(scope="module")
def scene_dir(robot, tmp_path_factory):
    d = tmp_path_factory.mktemp("families")
    write_scenes(generate(robot, ["bookshelf_small", "table_pick"], 2, seed=0), d)
    return d


def _fcl_free(robot, qs, obstacles, step=np.radians(0.5)):
    for a, b in zip(qs[:-1], qs[1:]):
        k = max(1, int(np.ceil(np.abs(b - a).max() / step)))
        if any(arm_hits(robot, a + t * (b - a), obstacles) for t in np.linspace(0, 1, k + 1)):
            return False
    return True


def test_bench_paths_free_and_summary_from_rows(robot, db20, scene_dir):
    files = sorted(scene_dir.glob("*.yaml"))
    out = run_bench(robot, db20, files, ("split", "ompl", "aorrtc"), budget_s=0.2)
    assert [r["family"] for r in out["scenes"]] == ["bookshelf_small"] * 2 + ["table_pick"] * 2
    from armdb.pipeline import plan_path
    for row, f in zip(out["scenes"], files):
        sc = load_scene(f)
        for p in ("split", "ompl", "aorrtc"):
            x = row[p]
            assert x["ok"] == x.get("oracle_free", False) or not x["ok"]
            if x["ok"]:
                assert x["time_s"] > 0 and x["tcp_length_m"] > 0
        if row["split"]["ok"]:        # plan again (deterministic) and check the path with python-fcl
            path = plan_path(robot, db20, sc, {"fallback": "none"}, planner="split", seed=0)
            assert _fcl_free(robot, path.waypoints_rad, sc.obstacles)
            assert path.planner == "split"
        if row["aorrtc"]["ok"]:
            assert row["aorrtc"]["time_s"] >= 0.2         # it spends its whole budget
    assert any(r["aorrtc"]["ok"] for r in out["scenes"]) and any(r["split"]["ok"] for r in out["scenes"])
    fam = out["families"]["bookshelf_small"]
    rows = [r for r in out["scenes"] if r["family"] == "bookshelf_small"]
    ok = [r["ompl"] for r in rows if r["ompl"]["ok"]]
    assert fam["ompl"]["success"] == len(ok) / 2
    if ok:
        assert fam["ompl"]["time_s"]["median"] == pytest.approx(np.median([x["time_s"] for x in ok]))
    assert out["families"]["all"]["n"] == 4


def test_oracle_finds_a_contact(robot):
    """The independent check is no rubber stamp: a path through a box is caught, one beside it passes."""
    from armdb.scene import parse_obstacles
    q0 = np.zeros(robot.dof)
    tcp = robot.tcp(q0)
    box = parse_obstacles([{"type": "box", "center": [float(tcp[0]), float(tcp[1]), float(tcp[2]) - 0.2],
                            "size": 0.05}])
    o = PathOracle(robot, box)
    q1 = q0.copy()
    q1[1] = np.radians(40)
    assert o.first_contact(np.stack([q1, q0])) is not None          # ends inside the box's column
    assert arm_hits(robot, q0, box)
    far = q0.copy()
    far[1] = np.radians(60)
    q2 = far.copy()
    q2[1] = np.radians(80)
    assert o.first_contact(np.stack([far, q2])) is None
    assert not arm_hits(robot, far, box) and not arm_hits(robot, q2, box)


def test_oracles_of_one_arm_share_its_geometry_not_their_obstacles(robot, tmp_path):
    """The arm's geometry is loaded once and copied: an oracle among no obstacles after one
    with a box about a link holds the arm and the floor alone and finds no contact there; a
    third with the box finds it again; the URDF file changed, it is loaded anew."""
    import os
    from armdb.model.robot import load_robot
    from armdb.scene import parse_obstacles
    from armdb.verify import oracle as O
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(robot.urdf_text)
    arm = load_robot(urdf)
    q0 = np.zeros(arm.dof)
    g = arm.geoms[-1]                                      # a box about the last link's geometry
    box = parse_obstacles([{"type": "box", "center": (arm.fk(q0)[g.body] @ g.pose)[:3, 3].tolist(), "size": 0.05}])
    before = set(O._GEOMETRY)
    with_box = PathOracle(arm, box)
    bare = PathOracle(arm, [])
    assert len(set(O._GEOMETRY) - before) == 1            # loaded once
    assert bare.geom.ngeoms == with_box.geom.ngeoms - 1
    assert with_box.hits(q0) and not bare.hits(q0)
    assert PathOracle(arm, box).hits(q0)
    st = urdf.stat()
    os.utime(urdf, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    seen = set(O._GEOMETRY)
    PathOracle(arm, [])
    assert len(set(O._GEOMETRY) - seen) == 1


def test_cli_writes_json_and_png(db20_path, scene_dir, tmp_path):
    out, png = tmp_path / "b.json", tmp_path / "b.png"
    r = CliRunner().invoke(main, ["bench", "planners", str(scene_dir), "--planners", "split,ompl",
                                  "--db", str(db20_path), "--out", str(out), "--png", str(png)])
    assert r.exit_code == 0, r.output
    data = json.loads(out.read_text())
    assert data["format"] == "armdb.bench_planners/1" and set(data["families"]) == {"bookshelf_small", "table_pick", "all"}
    assert png.stat().st_size > 10000 and "bookshelf_small" in r.output
    bad = CliRunner().invoke(main, ["bench", "planners", str(tmp_path / "none")])
    assert bad.exit_code == 2 and "error:" in bad.output


@pytest.mark.parametrize("arm", ["arm5", "so101"])
def test_oracle_prefilter_agrees_with_every_pair_asked(robot, arm):
    """The oracle's bounding-sphere filter changes no answer: at random configurations
    beside random boxes and spheres near the links (and below the floor), ``hits`` is
    pinocchio's computeCollisions over every pair, unfiltered."""
    import pinocchio as pin
    from armdb.model.robot import load_robot
    from armdb.model.urdf import ModelChoices
    from armdb.scene import parse_obstacles
    if arm == "so101":
        from test_urdf_model import PUBLISHED, erd
        robot = load_robot(erd() / PUBLISHED["so101"][0], ModelChoices(tool=PUBLISHED["so101"][1], acm_samples=200))
    rng = np.random.default_rng(4)
    hits = misses = 0
    for _ in range(12):
        q0 = rng.uniform(robot.lower, robot.upper)
        pts = [(robot.fk(q0)[g.body] @ g.pose)[:3, 3] for g in robot.geoms if g.body > 0]
        obs = parse_obstacles([{"type": "sphere", "center": (pts[rng.integers(len(pts))] + rng.normal(0, 0.03, 3)).tolist(),
                                "radius": 0.02},
                               {"type": "box", "center": (pts[rng.integers(len(pts))] + rng.normal(0, 0.03, 3)).tolist(),
                                "size": 0.03}])
        o = PathOracle(robot, obs)
        for q in q0 + rng.normal(0, 0.3, (15, robot.dof)):
            q = np.clip(q, robot.lower, robot.upper)
            want = bool(pin.computeCollisions(o.model, o.data, o.geom, o.gdata, o.q_of(q), True))
            assert o.hits(q) == want
            hits, misses = hits + want, misses + (not want)
    assert hits >= 20 and misses >= 20, (hits, misses)
