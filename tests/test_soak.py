"""scripts/soak: its independent checks catch what they claim, and a short soak of every
scene kind runs clean."""

import importlib.machinery
import importlib.util
import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from armdb.scene import parse_scene

ROOT = Path(__file__).resolve().parent.parent


def _soak():
    loader = importlib.machinery.SourceFileLoader("soak", str(ROOT / "scripts" / "soak"))
    spec = importlib.util.spec_from_loader("soak", loader)
    mod = importlib.util.module_from_spec(spec)
    loader.exec_module(mod)
    return mod


soak = _soak()


def _spline(q0, q1, duration):
    """A quintic Bezier at rest at both ends (velocity and acceleration zero) from q0 to q1."""
    ctrl = np.vstack([np.repeat(q0[None], 3, 0), np.repeat(q1[None], 3, 0)])
    return SimpleNamespace(duration=duration, knots=np.r_[np.zeros(6), np.ones(6)], ctrl=ctrl)


def test_limit_check_at_hand_computed_boundaries(robot):
    """Joint 1 moves d along the quintic smoothstep: peak speed 15/8 d/T, peak jerk 60 d/T^3.
    1 % inside either limit passes, 1 % outside fails, naming it."""
    q0 = (robot.lower + robot.upper) / 2
    d = np.radians(30.0)
    q1 = q0.copy()
    q1[0] += d
    names = lambda T: " ".join(soak.limit_violations(robot, soak.spline_dense(_spline(q0, q1, T))))
    t_speed = 15 / 8 * d / robot.velocity[0]
    t_jerk = (60 * d / robot.jerk[0]) ** (1 / 3)
    t_acc = (10 / np.sqrt(3) * d / robot.acceleration[0]) ** 0.5      # smoothstep's peak: 10/sqrt(3) d/T^2
    for T, name in ((t_speed, "speed"), (t_jerk, "jerk"), (t_acc, "acceleration")):
        assert name in names(T * 0.99), (name, T)
        assert name not in names(T * 1.01), (name, T)
    out = q0.copy()
    out[0] = robot.upper[0] + np.radians(1.0)
    assert any("position" in v for v in soak.limit_violations(robot, soak.spline_dense(_spline(q0, out, 60.0))))


def test_oracle_check_finds_a_path_through_an_obstacle(robot):
    """A result whose path passes through a sphere fails; the same path without it passes."""
    from oracle import PinOracle
    q0 = (robot.lower + robot.upper) / 2
    q1 = q0.copy()
    q1[0] += np.radians(60.0)
    mid = robot.tcp((q0 + q1) / 2)
    data = {"name": "t", "obstacles": [{"type": "sphere", "center": [float(x) for x in mid], "radius": 0.04}],
            "start": {"joints_deg": list(np.degrees(q0))}, "goal": {"joints_deg": list(np.degrees(q1))}}
    scene = parse_scene(data, "t")
    path = SimpleNamespace(waypoints_rad=np.array([q0, q1]), clearance={"certified_m": 0.5})
    res = SimpleNamespace(path=path, trajectory=None, summary={})
    row = soak.check_result(robot, scene, res, PinOracle(robot.urdf_path, scene.obstacles), None)
    assert row["path_contact"] and "collision" in soak.failed(row)
    assert "clearance bound" in soak.failed(row)             # a certified 0.5 m beside a contact
    free = parse_scene(dict(data, obstacles=[]), "t")
    path.clearance = {"certified_m": None}
    row = soak.check_result(robot, free, res, PinOracle(robot.urdf_path, ()), None)
    assert soak.failed(row) == []


@pytest.fixture(scope="module")
def pin_oracle(robot):
    from oracle import PinOracle
    return PinOracle(robot.urdf_path)


def _ctx(tmp_path, oracle, turn=0):
    return SimpleNamespace(dir=str(tmp_path), turn=turn, oracle=oracle)


def test_every_kind_makes_a_valid_scene(robot, pin_oracle, tmp_path):
    rng = np.random.default_rng(0)
    for i, kind in enumerate(soak.scene_kinds()):
        data = soak.make_scene(robot, kind, rng, i, _ctx(tmp_path, pin_oracle))
        scene = parse_scene(data, data["name"])
        assert len(scene.obstacles) >= 1


NEW_KINDS = {"posed": ("box", "cylinder"), "plane": ("plane",), "mesh": ("mesh",), "points": ("points",)}


@pytest.mark.parametrize("okind", list(NEW_KINDS))
def test_new_kinds_parse_with_free_ends(robot, pin_oracle, tmp_path, okind):
    """Four turns of each new kind (every file format): armdb parses the scene, the
    obstacles are of the kind, and the oracle (built from the mapping and its files) finds
    the start and goal configurations clear of them by the soak's END_CLEARANCE."""
    formats = set()
    for turn in range(4):
        rng = np.random.default_rng([7, turn])
        data = soak.make_scene(robot, (okind, "joints"), rng, turn, _ctx(tmp_path, pin_oracle, turn))
        scene = parse_scene(data, data["name"])
        assert {o.kind for o in scene.obstacles} <= set(NEW_KINDS[okind])
        for o in data["obstacles"]:
            formats.add(Path(o["file"]).suffix if "file" in o else "inline")
            if okind == "posed":
                assert {"orientation", "rpy_deg", "axis"} & set(o)
        pin_oracle.set_obstacles(data["obstacles"])
        ends = np.radians([data["start"]["joints_deg"], data["goal"]["joints_deg"]])
        hit, clear = pin_oracle.evaluate(ends)
        assert not hit.any() and clear.min() >= soak.END_CLEARANCE, (okind, turn, clear)
    if okind == "mesh":
        assert formats == {".stl", ".obj", ".ply", "inline"}
    if okind == "points":
        assert formats == {".ply", ".pcd", ".npy", "inline"}


# --- the oracle of the new kinds: hand-computed distances ------------------------------

def _distance(obstacle, center, radius=0.01, base=None):
    """coal's distance between a ball and the oracle's solids of one obstacle mapping."""
    import coal
    from oracle import solids
    ball, tf = coal.Sphere(radius), coal.Transform3s(np.eye(3), np.asarray(center, dtype=np.float64))
    return min(s.distance(ball, tf) for s in solids([obstacle], base))


def test_oracle_plane_distances_by_hand():
    """A ball of 1 cm above a plane z = 0.3 by 0.2 is 0.19 m from it; a plane turned by
    Ry(90 deg) (normal +x) as rpy, quaternion or normal gives the same 0.29 m."""
    assert _distance({"type": "plane", "center": [0, 0, 0.3]}, [0.1, 0.2, 0.5]) == pytest.approx(0.19, abs=1e-9)
    s = np.sqrt(0.5)
    for keys in ({"rpy_deg": [0, 90, 0]}, {"orientation": [s, 0, s, 0]}, {"normal": [2, 0, 0]}):
        ob = {"type": "plane", "center": [0.2, 0.7, -0.4], **keys}
        assert _distance(ob, [0.5, 0.3, -0.1]) == pytest.approx(0.29, abs=1e-9), keys


def test_oracle_posed_primitive_distances_by_hand():
    """A cylinder (r 2 cm, 0.2 m long) along x and a box (0.2 x 0.1 x 0.1) turned 90 deg
    about z: the distances follow the turned extents."""
    cyl = {"type": "cylinder", "center": [0.5, 0, 0.3], "radius": 0.02, "height": 0.2, "axis": [1, 0, 0]}
    assert _distance(cyl, [0.65, 0, 0.3]) == pytest.approx(0.04, abs=1e-9)
    assert _distance(cyl, [0.5, 0, 0.4]) == pytest.approx(0.07, abs=1e-9)
    box = {"type": "box", "center": [0.5, 0, 0.3], "size": [0.2, 0.1, 0.1], "rpy_deg": [0, 0, 90]}
    assert _distance(box, [0.5, 0.2, 0.3]) == pytest.approx(0.09, abs=1e-9)
    assert _distance(box, [0.7, 0.0, 0.3]) == pytest.approx(0.14, abs=1e-9)


def test_oracle_mesh_distances_by_hand(tmp_path):
    """A 0.2 x 0.1 x 0.1 box written as an STL in millimetres, scale 0.001, turned 90 deg
    about z: 0.09 m from a ball beside its long (now y) side, closed, and its centre inside;
    an inline open sheet: not closed, nothing inside."""
    import trimesh
    from oracle import closed_mesh, mapping_mesh, winding_numbers
    m = trimesh.creation.box(extents=[200.0, 100.0, 100.0])
    m.export(str(tmp_path / "box.stl"))
    ob = {"type": "mesh", "file": "box.stl", "scale": 0.001, "center": [0.5, 0, 0.3], "rpy_deg": [0, 0, 90]}
    assert _distance(ob, [0.5, 0.2, 0.3], base=tmp_path) == pytest.approx(0.09, abs=1e-6)
    assert _distance(ob, [0.7, 0.0, 0.3], base=tmp_path) == pytest.approx(0.14, abs=1e-6)
    V, F = mapping_mesh(ob, tmp_path)
    assert closed_mesh(V, F)
    assert abs(winding_numbers(np.array([[0.0, 0, 0], [0.0, 0.06, 0]]), V[F])).round(6).tolist() == [1.0, 0.0]
    sheet = {"type": "mesh", "vertices": [[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]],
             "faces": [[0, 1, 2], [0, 2, 3]], "scale": [0.1, 0.1, 1.0], "center": [0, 0, 0.2]}
    assert _distance(sheet, [0.0, 0.05, 0.35]) == pytest.approx(0.14, abs=1e-9)
    assert not closed_mesh(*mapping_mesh(sheet, None))


@pytest.mark.parametrize("fmt", ["ply", "pcd", "npy", "inline"])
def test_oracle_points_distances_by_hand(tmp_path, fmt):
    """Points (0, 0, 0) and (0.1, 0, 0), balls of 5 mm, posed at (0.3, 0, 0.2) turned 90 deg
    about z: the second point lands at (0.3, 0.1, 0.2), 0.085 m from a 1 cm ball at
    (0.3, 0.2, 0.2), whatever file holds them (a file with a NaN point, skipped); armdb
    reads the same points."""
    P = np.array([[0.0, 0, 0], [0.1, 0, 0]])
    ob = {"type": "points", "radius": 0.005, "center": [0.3, 0, 0.2], "orientation": [np.sqrt(0.5), 0, 0, np.sqrt(0.5)]}
    if fmt == "inline":
        ob["points"] = P.tolist()
    else:
        soak.write_points(tmp_path / f"c.{fmt}", np.insert(P, 1, [0.2, np.nan, 0.0], axis=0))
        ob.update(file=str(tmp_path / f"c.{fmt}"), skip_nonfinite=True)
    assert _distance(ob, [0.3, 0.2, 0.2]) == pytest.approx(0.085, abs=1e-6)
    scene = parse_scene({"obstacles": [ob], "start": {"joints_deg": [0] * 5}, "goal": {"joints_deg": [0] * 5}}, "t")
    assert np.allclose(scene.obstacles[0].cloud.points, P, atol=1e-7)


def test_oracle_refuses_unknown_kinds():
    from oracle import coal_shape, shape, solids
    for f in (coal_shape, shape):
        with pytest.raises(ValueError):
            f(4, [0.0, 0.0, 0.0])
    with pytest.raises(ValueError):
        solids([{"type": "cone", "center": [0, 0, 0]}])


def test_oracle_counts_a_body_inside_a_closed_mesh(robot, pin_oracle):
    """link5's box at the centre of a closed icosphere of 0.3 m: coal's distance to the
    surface is positive, the oracle's clearance is 0 (inside); inside an open hemisphere
    it is the distance."""
    import coal
    import trimesh
    from oracle import mesh_solid
    i = next(k for k, g in enumerate(pin_oracle.shapes) if isinstance(g, coal.Box) and pin_oracle.joint[k] > 0)
    tf = coal.Transform3s(np.eye(3), np.array([0.4, 0.0, 0.5]))
    m = trimesh.creation.icosphere(subdivisions=2, radius=0.3)
    closed = mesh_solid(m.vertices, m.faces, np.eye(3), tf.getTranslation(), True)
    d = coal.distance(pin_oracle.shapes[i], tf, closed.geometry, closed.tf, coal.DistanceRequest(), coal.DistanceResult())
    assert d > 0.2
    assert pin_oracle._clearance(i, tf, closed) == 0.0
    up = m.vertices[m.faces].mean(axis=1)[:, 2] > 0
    shell = mesh_solid(m.vertices, m.faces[up], np.eye(3), tf.getTranslation(), False)
    assert pin_oracle._clearance(i, tf, shell) > 0.2


# --- the oracle catches a path through each new kind -----------------------------------

def _through_and_clear(robot, tmp_path):
    """(q0, q1, {kind: (obstacles the straight move q0 -> q1 passes through, the same
    moved or turned clear of it)}): q0 -> q1 swings joint 1 from -30 to 30 deg with the arm
    reaching out (TCP 0.9 m out, 0.5 m up); the obstacles sit at the TCP of the middle."""
    import trimesh
    q0 = np.radians([-30.0, 50.0, 40.0, 0.0, 0.0])
    q1 = q0.copy()
    q1[0] += np.radians(60.0)
    mid = robot.tcp((q0 + q1) / 2)
    c = [float(x) for x in mid]
    far = [float(x) for x in mid + [0, 0, 1.5]]
    radial = np.array([mid[0], mid[1], 0.0]) / np.hypot(mid[0], mid[1])
    rod = {"type": "cylinder", "center": [float(x) for x in mid + 0.15 * radial], "radius": 0.01, "height": 0.6}
    m = trimesh.creation.torus(major_radius=0.05, minor_radius=0.02)
    m.export(str(tmp_path / "torus.obj"))
    ring = {"type": "mesh", "file": str(tmp_path / "torus.obj"), "scale": [1.0, 1.0, 1.0]}
    g = np.linspace(-0.04, 0.04, 9)
    cube = np.stack(np.meshgrid(g, g, g), -1).reshape(-1, 3)
    soak.write_points(tmp_path / "cube.pcd", cube)
    cloud = {"type": "points", "file": str(tmp_path / "cube.pcd"), "radius": 0.004, "downsample": 0.02}
    wall_n = [float(x) for x in -radial]
    return q0, q1, {
        # a rod reaching from beyond the TCP through it, or standing upright out there
        "posed": ([dict(rod, axis=[float(x) for x in radial])], [dict(rod, rpy_deg=[0, 0, 0])]),
        "plane": ([{"type": "plane", "center": [float(x) for x in mid - 0.05 * radial], "normal": wall_n}],
                  [{"type": "plane", "center": [float(x) for x in mid + 1.5 * radial], "normal": wall_n}]),
        "mesh": ([dict(ring, center=c, rpy_deg=[90, 0, 0])], [dict(ring, center=far)]),
        "points": ([dict(cloud, center=c)], [dict(cloud, center=far)]),
        "inline mesh": ([{"type": "mesh", "center": c, "vertices": [[-0.2, -0.2, 0], [0.2, -0.2, 0], [0, 0.3, 0]],
                          "faces": [[0, 1, 2]], "orientation": [1, 0, 0, 0]}],
                        [{"type": "mesh", "center": far, "vertices": [[-0.2, -0.2, 0], [0.2, -0.2, 0], [0, 0.3, 0]],
                          "faces": [[0, 1, 2]]}]),
    }


@pytest.mark.parametrize("kind", ["posed", "plane", "mesh", "points", "inline mesh"])
def test_oracle_check_catches_a_path_through_each_new_kind(robot, pin_oracle, tmp_path, kind):
    """The soak's check fails a path through the obstacle (collision, and the certified
    0.5 m above the oracle's clearance) and passes the same path beside the obstacle
    moved or turned clear of it."""
    q0, q1, cases = _through_and_clear(robot, tmp_path)
    through, clear = cases[kind]
    path = SimpleNamespace(waypoints_rad=np.array([q0, q1]), clearance={"certified_m": 0.5})
    res = SimpleNamespace(path=path, trajectory=None, summary={})
    for obstacles, bad in ((through, True), (clear, False)):
        pin_oracle.set_obstacles(obstacles)
        scene = parse_scene({"obstacles": obstacles, "start": {"joints_deg": list(np.degrees(q0))},
                             "goal": {"joints_deg": list(np.degrees(q1))}}, "t")
        path.clearance = {"certified_m": 0.5 if bad else 0.0}
        row = soak.check_result(robot, scene, res, pin_oracle, None)
        if bad:
            assert row["path_contact"] and {"collision", "clearance bound"} <= set(soak.failed(row)), kind
        else:
            assert soak.failed(row) == [] and row["path_clearance_m"] > 0.01, (kind, row)


@pytest.mark.slow
def test_short_soak_is_clean(tmp_path):
    out = tmp_path / "soak.json"
    n = len(soak.scene_kinds())
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "soak"), "--count", str(n), "--quick",
                        "--out", str(out)], capture_output=True, text=True, timeout=3600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    s = json.loads(out.read_text())["summary"]
    assert s["scenes"] == n and s["tracebacks"] == 0 and s["collisions"] == 0
    assert s["planned"] >= n // 2


def test_oracle_cloud_agrees_with_one_sphere_at_a_time():
    """The cloud's nearest-first distance equals the least of coal's distances to each
    ball, and finds contact where one of them does, for link-sized boxes and cylinders
    turned and placed at random among 300 balls (some touching)."""
    import coal
    from oracle import Balls, Solid
    from scipy.spatial.transform import Rotation
    rng = np.random.default_rng(3)
    P = rng.uniform(-0.1, 0.1, (300, 3))
    cloud, each = Balls(P, 0.004), [Solid(coal.Sphere(0.004), np.eye(3), p) for p in P]
    contacts = 0
    for k in range(60):
        g = coal.Box(0.08, 0.036, 0.026) if k % 2 else coal.Cylinder(0.02, 0.3)
        tf = coal.Transform3s(Rotation.random(random_state=k).as_matrix(), rng.uniform(-0.2, 0.2, 3))
        want = min(s.distance(g, tf) for s in each)
        got = cloud.distance(g, tf)
        contacts += want <= 0
        assert (got <= 0) == (want <= 0), k
        if want > 0:
            assert got == pytest.approx(want, abs=1e-9)
    assert 10 <= contacts <= 50


def test_moving_obstacles_are_refused_by_the_query_so_not_soaked(robot):
    """Why the soak has no motion kind: a query plans a still scene and refuses a moving
    obstacle with a one-line error naming its field (the soak would count it a failure to
    plan, not check a path)."""
    from armdb.errors import ArmdbError
    from armdb.pipeline import Outputs, QueryRequest, query
    data = {"obstacles": [{"type": "sphere", "center": [0.4, 0, 0.4], "radius": 0.05,
                           "motion": [{"t": 0.0}, {"t": 1.0, "center": [0.4, 0.2, 0.4]}]}],
            "start": {"joints_deg": [0, 30, 30, 0, 0]}, "goal": {"joints_deg": [40, 30, 30, 0, 0]}}
    with pytest.raises(ArmdbError, match=r"obstacles\[0\]\.motion: a path is planned in a still scene"):
        query(parse_scene(data, "m"), QueryRequest(trajectory=False, outputs=Outputs()), robot)


def test_oracle_plane_clearance_is_the_support_function_by_hand(robot, pin_oracle):
    """At random configurations, the oracle's clearance from a turned plane and its
    support() equal the least n . x over the moving links' primitives, computed by hand
    from their poses (0 clearance, contact, when a link is behind the plane)."""
    rng = np.random.default_rng(5)

    def lowest(kind, T, s, n):
        lo = T[:3, :3].T @ n
        if kind == 0:
            return n @ T[:3, 3] - s[0]
        if kind == 1:
            return n @ T[:3, 3] - 0.5 * np.abs(lo) @ s
        return n @ T[:3, 3] - 0.5 * s[1] * abs(lo[2]) - s[0] * np.hypot(lo[0], lo[1])

    behind = 0
    for _ in range(30):
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        c = rng.uniform(0.2, 0.5) * rng.normal(size=3)
        pin_oracle.set_obstacles([{"type": "plane", "center": [float(x) for x in c], "normal": [float(x) for x in n]}])
        q = rng.uniform(robot.lower, robot.upper)
        F = robot.fk(q)
        least = min(lowest(g.kind, F[g.body] @ g.pose, g.size, n) for g in robot.geoms if g.body > 0)
        hit, clear = pin_oracle.evaluate(q[None])
        assert pin_oracle.support(q, n) <= least + 1e-9
        if least - n @ c > 1e-6:
            assert clear[0] == pytest.approx(least - n @ c, abs=1e-7)
        elif least - n @ c < -1e-6:
            behind += 1
            assert hit[0] and clear[0] <= 0
    assert 3 <= behind <= 27
