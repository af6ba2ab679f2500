"""The meshcat viewer (armdb.viz.meshcat, ``armdb show``): scene contents from the viewer's own
scene tree, and what headless Chromium renders of the page."""

from __future__ import annotations

import base64
import re
import shutil
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest
from click.testing import CliRunner

from armdb.viz import meshcat as viz
from armdb.cli import main
from armdb.grid import VoxelGrid
from armdb.model.robot import load_robot
from armdb.scene import Obstacle

from sim_helpers import quintic_trajectory, write

pytestmark = pytest.mark.filterwarnings("ignore:zmq.eventloop.ioloop is deprecated:DeprecationWarning")

ROBOT = load_robot()
CHROMIUM = shutil.which("chromium")
needs_chromium = pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed")

SCENE = {"name": "viz", "obstacles": [
    {"type": "sphere", "center": [0.25, 0.15, 0.25], "radius": 0.05},
    {"type": "box", "center": [0.30, 0.10, 0.10], "size": [0.1, 0.1, 0.1]},
    {"type": "cylinder", "center": [0.35, 0.30, 0.20], "radius": 0.05, "height": 0.15}]}
# a big early motion so that the animation visibly moves the arm within a few seconds
WAYPOINTS = [(0, 0, 0, 0, 0), (30, 30, 15, 0, 0), (60, 60, 30, 0, 0)]


@pytest.fixture(scope="module")
def traj():
    return quintic_trajectory(ROBOT, WAYPOINTS, scene=SCENE, jerk_frac=4.0)


@pytest.fixture
def viewer(traj):
    url = viz.show(traj, block=False, voxel_mm=20, echo=None)
    v = viz.viewer_for(url)
    yield v
    v.close()


def screenshot(url, path, tmp_path, budget_ms=3000, size=(800, 600)):
    out = subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--use-angle=swiftshader",
                          "--enable-unsafe-swiftshader", "--hide-scrollbars", f"--user-data-dir={tmp_path / 'chrome'}",
                          f"--screenshot={path}", f"--window-size={size[0]},{size[1]}",
                          f"--virtual-time-budget={budget_ms}", url], capture_output=True, timeout=120)
    assert out.returncode == 0 and path.exists(), out.stderr.decode()[-2000:]
    from PIL import Image
    return np.asarray(Image.open(path).convert("RGB")).astype(int)


def scene_commands(html):
    """The drawing commands embedded in the viewer's static HTML (msgpack, base64)."""
    import umsgpack
    return [umsgpack.unpackb(base64.b64decode(b))
            for b in re.findall(r'data:application/octet-binary;base64,([A-Za-z0-9+/=]+)', html)]


MIN_PIXELS = {"red obstacles": 300, "blue links": 300, "orange links": 150, "green gripper": 40}


def rendered(img):
    counts = colour_counts(img)
    return all(counts[k] >= v for k, v in MIN_PIXELS.items())


def colour_counts(img):
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return {
        "red obstacles": int(np.sum((r > 140) & (g < 110) & (b < 110))),
        "blue links": int(np.sum((b > 120) & (r < 100) & (g < 150))),
        "orange links": int(np.sum((r > 170) & (g > 80) & (g < 175) & (b < 70))),
        "green gripper": int(np.sum((g > 120) & (r < 120) & (b < 120))),
    }


# -- voxels ------------------------------------------------------------------------------

GRID = VoxelGrid(np.full(3, -0.4), 0.02, (40, 40, 40), "morton")


def test_viewer_voxels_are_the_databases(db20):
    """The viewer draws the voxels a query of the database reads."""
    obs = [Obstacle("sphere", np.array([0.25, 0.15, 0.25]), radius=0.05),
           Obstacle("box", np.array([0.31, -0.12, 0.107]), size=np.array([0.07, 0.05, 0.11]))]
    for ob in obs:
        np.testing.assert_array_equal(db20.voxels.ids(viz.obstacle_voxels(ob, db20.voxels)),
                                      db20.obstacle_voxels([ob]))


def test_box_voxels_on_the_grid():
    # a 0.1 m box spanning [0.05, 0.15]^3 meets the closed voxels 2..7 on each axis (edge 0.02)
    idx = viz.obstacle_voxels(Obstacle("box", np.array([0.1, 0.1, 0.1]), size=np.array([0.1, 0.1, 0.1])), GRID)
    assert len(idx) == 6 ** 3
    assert idx.min(axis=0).tolist() == [22, 22, 22] and idx.max(axis=0).tolist() == [27, 27, 27]


@pytest.mark.parametrize("ob", [
    Obstacle("sphere", np.array([0.25, 0.15, 0.25]), radius=0.05),
    Obstacle("cylinder", np.array([0.35, 0.3, 0.2]), radius=0.05, height=0.15),
    Obstacle("box", np.array([0.31, -0.12, 0.107]), size=np.array([0.07, 0.05, 0.11])),
])
def test_voxels_cover_the_obstacle_and_no_more(ob):
    edge = GRID.edge
    idx = viz.obstacle_voxels(ob, GRID)
    got = {tuple(v) for v in idx}
    # every voxel holding a point of the obstacle is there (no false negatives) ...
    rng = np.random.default_rng(0)
    kind, T, size = ob.arrays()
    u = rng.uniform(-1, 1, (20000, 3))
    if ob.kind == "sphere":
        p = u[np.linalg.norm(u, axis=1) <= 1] * ob.radius
    elif ob.kind == "cylinder":
        p = u[np.hypot(u[:, 0], u[:, 1]) <= 1] * [ob.radius, ob.radius, ob.height / 2]
    else:
        p = u * np.asarray(ob.size) / 2
    p = p + ob.center
    assert {tuple(v) for v in np.floor((p - GRID.origin) / edge).astype(int)} <= got
    # ... and every voxel listed touches it: its centre is within half a diagonal
    centres = GRID.origin + (idx + 0.5) * edge
    if ob.kind == "sphere":
        dist = np.linalg.norm(centres - ob.center, axis=1) - ob.radius
    elif ob.kind == "cylinder":
        dr = np.hypot(*(centres[:, :2] - ob.center[:2]).T) - ob.radius
        dz = np.abs(centres[:, 2] - ob.center[2]) - ob.height / 2
        dist = np.hypot(np.maximum(dr, 0), np.maximum(dz, 0))
    else:
        dist = np.linalg.norm(np.maximum(np.abs(centres - ob.center) - np.asarray(ob.size) / 2, 0), axis=1)
    assert np.all(dist <= edge * np.sqrt(3) / 2 + 1e-12)


# -- the viewer --------------------------------------------------------------------------

def test_scene_tree_has_the_expected_objects(viewer, traj):
    cmds = scene_commands(viewer.static_html())
    objects = {c["path"] for c in cmds if c["type"] == "set_object"}
    pre = "/meshcat/armdb"
    expected = {f"{pre}/robot/{b}/0" for b in ROBOT.body_names} | {f"{pre}/robot/link5/{k}" for k in range(3)}
    expected |= {f"{pre}/obstacles/0_sphere", f"{pre}/obstacles/1_box", f"{pre}/obstacles/2_cylinder",
                 f"{pre}/voxels/0", f"{pre}/voxels/1", f"{pre}/voxels/2", f"{pre}/ee_path", f"{pre}/floor"}
    expected |= {f"{pre}/waypoints/{k}" for k in range(len(WAYPOINTS))}
    assert expected <= objects, expected - objects
    robot_geoms = [p for p in objects if p.startswith(f"{pre}/robot/")]
    assert len(robot_geoms) == len(ROBOT.geoms)
    # the end-effector polyline is the TCP path of the trajectory
    line = next(c for c in cmds if c["type"] == "set_object" and c["path"] == f"{pre}/ee_path")
    geom = line["object"]["geometries"][0]["data"]["attributes"]["position"]
    pts = np.frombuffer(geom["array"].data, dtype=np.float32).reshape(-1, 3)
    np.testing.assert_allclose(pts, ROBOT.tcp(np.array(traj["q"])), atol=1e-6)
    # the motion is an animation of every moving body, in real time
    anim = next(c for c in cmds if c["type"] == "set_animation")
    paths = {a["path"] for a in anim["animations"]}
    assert paths == {f"{pre}/robot/{b}" for b in ROBOT.body_names[1:]}
    clip = anim["animations"][0]["clip"]
    n_frames = len(clip["tracks"][0]["keys"])
    assert n_frames == int(np.floor(traj["t"][-1] * clip["fps"])) + 1


@needs_chromium
def test_chromium_renders_the_scene_and_the_animation(viewer, tmp_path):
    early = screenshot(viewer.url, tmp_path / "early.png", tmp_path, budget_ms=150)
    # the scene comes from the viewer's server in real time, while Chromium's virtual clock
    # runs on: on a loaded machine the 2 s animation can start late in it, so a later
    # moment is taken again with more virtual time (the animation holds its last pose)
    for budget in (4000, 8000, 16000):
        late = screenshot(viewer.url, tmp_path / f"late{budget}.png", tmp_path, budget_ms=budget)
        moved = np.any(np.abs(early - late) > 40, axis=-1)
        if moved.mean() > 0.005:
            break
    for img in (early, late):
        quant = {tuple(c) for c in (img.reshape(-1, 3) // 16)}
        assert len(quant) > 40                       # not blank: many distinct colours
        assert rendered(img), colour_counts(img)
    # the arm moved between the two moments (the animation plays), the obstacles did not
    assert moved.mean() > 0.005
    assert abs(colour_counts(early)["red obstacles"] - colour_counts(late)["red obstacles"]) < \
        0.5 * colour_counts(early)["red obstacles"]


def _free_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


@needs_chromium
def test_show_command_serves_until_ctrl_c(traj, tmp_path):
    path = write(traj, tmp_path / "t.json")
    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-c", "from armdb.cli import main; main()", "show", str(path),
                             "--port", str(port)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert line.startswith("meshcat viewer: http://127.0.0.1:") and f":{port}/" in line, \
            line + proc.stderr.read() if proc.poll() is not None else line
        url = line.split(": ", 1)[1].strip()
        assert "Ctrl-C" in proc.stdout.readline()
        img = screenshot(url, tmp_path / "cli.png", tmp_path, budget_ms=1500)
        assert rendered(img), colour_counts(img)
        assert proc.poll() is None                          # still serving
        proc.send_signal(signal.SIGINT)
        assert proc.wait(20) == 0
        # the server went away with it
        time.sleep(0.3)
        with pytest.raises(OSError):
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def test_port_in_use_and_bad_input_are_errors(traj, tmp_path):
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen()
    try:
        code = CliRunner().invoke(main, ["show", str(write(traj, tmp_path / "t.json")), "--port",
                                         str(s.getsockname()[1])])
        assert code.exit_code == 2 and code.output.startswith("error: port ")
    finally:
        s.close()
    r = CliRunner().invoke(main, ["show", str(tmp_path / "missing.json")])
    assert r.exit_code == 2 and r.output.startswith("error: ") and len(r.output.strip().splitlines()) == 1
    r = CliRunner().invoke(main, ["show", str(tmp_path / "t.json"), "--voxel", "0"])
    assert r.exit_code == 2 and "--voxel" in r.output


def test_show_help_lists_options():
    r = CliRunner().invoke(main, ["show", "--help"])
    flat = " ".join(r.output.split())
    assert r.exit_code == 0 and "--voxels" in flat and "[default: 20.0]" in flat and "--port" in flat


# -- a published arm with meshes ---------------------------------------------------------

def test_so101_meshes_are_sent_where_pinocchio_puts_them(tmp_path):
    """The SO-101's collision meshes in the scene tree: one mesh object per geometry, and
    per link the world bounding box of what is sent (vertices posed by the body's and the
    geometry's transforms) equals that of the meshes pinocchio loads (assimp) posed by its
    own FK."""
    from oracle_mesh import MeshOracle
    from test_urdf_model import PUBLISHED, erd
    from armdb.model.urdf import ModelChoices
    rel, tool, _, _ = PUBLISHED["so101"]
    robot = load_robot(erd() / rel, ModelChoices(tool=tool, acm_samples=200))
    oracle = MeshOracle(erd() / rel, [erd().parent.parent], robot)
    q = np.radians([[20, -30, 40, 25, -60], [-40, 10, -20, 60, 90]])
    ts = np.linspace(0.0, 1.0, 201)                    # 5 ms samples of a straight joint motion
    qs = q[0] + ts[:, None] * (q[1] - q[0])
    t = {"format": "armdb.trajectory/1", "armdb_version": "test", "urdf": robot.urdf_path,
         "joint_names": list(robot.joint_names), "scene": None, "waypoints_deg": np.degrees(q).tolist(),
         "t": ts.tolist(), "q": qs.tolist(), **{k: np.zeros_like(qs).tolist() for k in ("qd", "qdd", "qddd", "tau")},
         "metrics": {}}
    url = viz.show(t, block=False, robot=robot, obstacles=[], echo=None)
    v = viz.viewer_for(url)
    try:
        cmds = scene_commands(v.static_html())
    finally:
        v.close()
    pre = "/meshcat/armdb/robot"
    objects = {c["path"]: c["object"] for c in cmds if c["type"] == "set_object" and c["path"].startswith(pre)}
    transforms = {c["path"]: np.array(c["matrix"], dtype=float).reshape(4, 4).T
                  for c in cmds if c["type"] == "set_transform"}
    assert len(objects) == len(robot.geoms) == len(oracle.geom.geometryObjects)
    ours: dict[str, list] = {}
    for path, obj in objects.items():
        body, k = path[len(pre) + 1:].rsplit("/", 1)
        g = [x for x in robot.geoms if robot.body_names[x.body] == body][int(k)]
        geom = obj["geometries"][0]
        assert geom["type"] == "BufferGeometry"          # a triangle mesh, not a primitive
        V = np.frombuffer(geom["data"]["attributes"]["position"]["array"].data, dtype=np.float32).reshape(-1, 3)
        assert len(V) == len(g.shape.mesh.vertices)
        T = transforms[f"{pre}/{body}"] @ transforms[path]
        ours.setdefault(g.link, []).append(V @ T[:3, :3].T + T[:3, 3])
    T = oracle.pose(q[0])
    theirs: dict[str, list] = {}
    for i, go in enumerate(oracle.geom.geometryObjects):
        P = oracle.vertices[i][0]
        theirs.setdefault(oracle.links[i], []).append(P @ T[i].getRotation().T + T[i].getTranslation())
    assert set(ours) == set(theirs)
    for link in ours:
        a, b = np.concatenate(ours[link]), np.concatenate(theirs[link])
        np.testing.assert_allclose([a.min(axis=0), a.max(axis=0)], [b.min(axis=0), b.max(axis=0)], atol=2e-6,
                                   err_msg=link)


def _camera_world(cmds):
    """The default camera's position (world, z up) from the viewer's commands."""
    c = [c for c in cmds if c["type"] == "set_property" and c["path"] == "/Cameras/default/rotated/<object>"
         and c["property"] == "position"][-1]["value"]
    return np.array([c[0], -c[2], c[1]])          # its frame is y-up: local (x, y, z) = world (x, z, -y)


def _reach_in_view(robot, cam, fov_deg=75.0):
    """(how far off the view axis the reach sphere's far edge lies, its angular radius), as
    fractions of the vertical half field of view: a pinhole camera at ``cam`` aimed at the
    world origin, the sphere of reach_radius about joint 1's origin."""
    c = robot.joint_origins[0][:3, 3]
    to_c, axis = c - cam, -cam / np.linalg.norm(cam)
    dist = np.linalg.norm(to_c)
    off = np.arccos(np.clip(to_c @ axis / dist, -1.0, 1.0))
    rad = np.arcsin(min(1.0, robot.reach_radius() / dist))
    half = np.radians(fov_deg) / 2
    return (off + rad) / half, rad / half


def test_the_camera_frames_every_arm_by_its_reach(viewer):
    """The shipped arm (1.15 m reach, through the viewer's own commands) and the SO-101
    (0.5 m): the reach sphere lies inside the picture and fills most of its height."""
    from test_urdf_model import PUBLISHED, erd
    from armdb.model.urdf import ModelChoices
    rel, tool, _, _ = PUBLISHED["so101"]
    so101 = load_robot(erd() / rel, ModelChoices(tool=tool, acm_samples=200))
    cam5 = _camera_world(scene_commands(viewer.static_html()))
    np.testing.assert_allclose(cam5, viz.camera_position(ROBOT))
    for robot, cam in ((ROBOT, cam5), (so101, viz.camera_position(so101))):
        edge, size = _reach_in_view(robot, cam)
        assert edge <= 1.0 and size >= 0.8, (robot.name, edge, size)
    half, step = viz.floor_size(so101)
    assert step == 0.05 and 0.3 <= half <= 0.4
