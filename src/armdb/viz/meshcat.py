"""The meshcat viewer (``armdb show``, ``armdb query ... --show``).

Scene tree (all under ``/meshcat/armdb``)::

    robot/<body>/<k>        the arm's collision geometry (primitives and meshes, from the
                            URDF), animated per body
    obstacles/<i>_<kind>    the scene's obstacles
    voxels/<i>              optional: the voxels each obstacle occupies (cubes, one mesh)
    ee_path                 end-effector (TCP) path, polyline
    waypoints/<k>           the discrete path's waypoints (TCP), small spheres

The trajectory plays as a meshcat animation (also under the viewer's "Animations"
controls). The viewer runs its own meshcat server in a child process; ``show`` prints
the web address and, when blocking, serves until Ctrl-C.
"""

from __future__ import annotations

import atexit
import os
import subprocess
import sys
import time
from dataclasses import dataclass

import numpy as np

from ..errors import ArmdbError
from ..grid import VoxelGrid
from ..model.robot import RobotModel
from ..traj.trajfile import read_trajectory
from ..verify.sim import robot_for, scene_obstacles

ROOT = "armdb"
BODY_COLOURS = [0x5a5a66, 0xe68c1a, 0x3373cc, 0xe68c1a, 0x3373cc, 0x4db34d, 0xcc66cc]
OBSTACLE_COLOUR = 0xd93333
VOXEL_COLOUR = 0xffa040
PATH_COLOUR = 0x111111
WAYPOINT_COLOUR = 0xffdd00

# ---------------------------------------------------------------------------------------
# voxels
# ---------------------------------------------------------------------------------------

def obstacle_voxels(ob, grid: VoxelGrid) -> np.ndarray:
    """Integer indices (k, 3) of the voxels of ``grid`` (a database's voxel grid) whose
    closed box meets the obstacle: the same voxels a query reads."""
    return grid.index(ob.shape.voxelize(grid))


def voxel_mesh(idx: np.ndarray, edge: float, shrink: float = 0.85, origin=(0.0, 0.0, 0.0)):
    """Vertices and triangles of one cube per voxel (shrunk so single voxels show)."""
    corners = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=float)
    corners = (corners - 0.5) * shrink + 0.5
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tri = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))])
    V = ((idx[:, None, :] + corners[None]) * edge).reshape(-1, 3) + origin
    F = (tri[None] + 8 * np.arange(len(idx))[:, None, None]).reshape(-1, 3)
    return V, F


# ---------------------------------------------------------------------------------------
# server
# ---------------------------------------------------------------------------------------

# The server runs in its own session (Ctrl-C in the terminal reaches only the caller, who
# then stops it) and exits by itself when its parent process goes away.
_SERVER = (
    "import os, sys, threading, time\n"
    "parent = int(sys.argv[2])\n"
    "def watch():\n"
    "    while os.getppid() == parent:\n"
    "        time.sleep(0.5)\n"
    "    os._exit(0)\n"
    "threading.Thread(target=watch, daemon=True).start()\n"
    "from meshcat.servers.zmqserver import ZMQWebSocketBridge\n"
    "port = None if sys.argv[1] == 'auto' else int(sys.argv[1])\n"
    "try:\n"
    "    b = ZMQWebSocketBridge(port=port)\n"
    "except OSError as e:\n"
    "    print('error=' + str(e), flush=True)\n"
    "    sys.exit(3)\n"
    "print('zmq_url=' + b.zmq_url, flush=True)\n"
    "print('web_url=' + b.web_url, flush=True)\n"
    "try:\n"
    "    b.run()\n"
    "except KeyboardInterrupt:\n"
    "    pass\n"
)


def _start_server(port: int | None, timeout: float = 20.0):
    proc = subprocess.Popen([sys.executable, "-u", "-c", _SERVER, "auto" if port is None else str(int(port)),
                             str(os.getpid())],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL,
                            start_new_session=True)
    zmq_url = web_url = None
    t0 = time.monotonic()
    while web_url is None:
        line = proc.stdout.readline().decode("utf-8", "replace").strip()
        if line.startswith("zmq_url="):
            zmq_url = line[len("zmq_url="):]
        elif line.startswith("web_url="):
            web_url = line[len("web_url="):]
        elif line.startswith("error=") or (not line and proc.poll() is not None):
            proc.wait()
            why = line[len("error="):] if line.startswith("error=") else f"exit code {proc.returncode}"
            raise ArmdbError(f"port {port}: cannot start the meshcat server ({why})")
        if time.monotonic() - t0 > timeout:
            proc.kill()
            proc.wait()
            raise ArmdbError("the meshcat server did not start")
    return proc, zmq_url, web_url


@dataclass
class Viewer:
    """A running meshcat server with the visualizer talking to it."""
    vis: object
    proc: subprocess.Popen
    url: str

    def close(self):
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self in _OPEN:
            _OPEN.remove(self)

    def static_html(self) -> str:
        return self.vis.static_html()


_OPEN: list[Viewer] = []


@atexit.register
def close_all():
    for v in list(_OPEN):
        v.close()


def open_viewer(port: int | None = None) -> Viewer:
    import contextlib
    import io

    import meshcat
    proc, zmq_url, web_url = _start_server(port)
    try:
        with contextlib.redirect_stdout(io.StringIO()):      # meshcat prints the URL itself
            vis = meshcat.Visualizer(zmq_url=zmq_url)
    except Exception:
        proc.kill()
        proc.wait()
        raise
    v = Viewer(vis, proc, web_url)
    _OPEN.append(v)
    return v


# ---------------------------------------------------------------------------------------
# drawing
# ---------------------------------------------------------------------------------------

def _material(colour, opacity=1.0):
    import meshcat.geometry as mg
    return mg.MeshLambertMaterial(color=colour, opacity=opacity, transparent=opacity < 1.0)


def draw_robot(vis, robot: RobotModel, q):
    """The arm's collision geometry (primitives, meshes) under robot/<body>/<k>; body
    transforms at q."""
    F = robot.fk(np.asarray(q, dtype=float))
    counts: dict[int, int] = {}
    for g in robot.geoms:
        k = counts.get(g.body, 0)
        counts[g.body] = k + 1
        geom, T = g.shape.meshcat_object()
        node = vis[f"{ROOT}/robot/{robot.body_names[g.body]}/{k}"]
        node.set_object(geom, _material(BODY_COLOURS[g.body % len(BODY_COLOURS)]))
        node.set_transform(T)
    for b, name in enumerate(robot.body_names):
        vis[f"{ROOT}/robot/{name}"].set_transform(F[b])


def obstacle_path(i, ob) -> str:
    return f"{ROOT}/obstacles/{i}_{ob.kind}"


def draw_obstacles(vis, obstacles, grid: VoxelGrid | None = None):
    """The obstacles; with ``grid`` (a database's voxel grid) also the voxels they occupy."""
    import meshcat.geometry as mg
    for i, ob in enumerate(obstacles):
        geom, T = ob.shape.meshcat_object()
        node = vis[obstacle_path(i, ob)]
        node.set_object(geom, _material(OBSTACLE_COLOUR, 1.0 if grid is not None else 0.8))
        node.set_transform(T)
        if grid is not None:
            idx = obstacle_voxels(ob, grid)
            if len(idx):
                V, F = voxel_mesh(idx, grid.edge, origin=grid.origin)
                vis[f"{ROOT}/voxels/{i}"].set_object(mg.TriangularMeshGeometry(V, F),
                                                     _material(VOXEL_COLOUR, 0.3))


def draw_path(vis, robot: RobotModel, q, waypoints_q=None):
    import meshcat.geometry as mg
    tcp = robot.tcp(np.asarray(q, dtype=float))
    vis[f"{ROOT}/ee_path"].set_object(mg.Line(mg.PointsGeometry(tcp.T.astype(np.float32)),
                                              mg.LineBasicMaterial(color=PATH_COLOUR, linewidth=2)))
    if waypoints_q is not None and len(waypoints_q):
        W = robot.tcp(np.asarray(waypoints_q, dtype=float))
        for k, p in enumerate(W):
            node = vis[f"{ROOT}/waypoints/{k}"]
            node.set_object(mg.Sphere(0.008), _material(WAYPOINT_COLOUR))
            T = np.eye(4)
            T[:3, 3] = p
            node.set_transform(T)


def animate(vis, robot: RobotModel, t, q, fps: int = 30, repetitions: int = 1):
    """The motion as a meshcat animation in real time."""
    from meshcat.animation import Animation
    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float)
    n_frames = max(2, int(np.floor((t[-1] - t[0]) * fps)) + 1)
    ft = t[0] + np.arange(n_frames) / fps
    qf = np.stack([np.interp(ft, t, q[:, j]) for j in range(q.shape[1])], axis=1)
    F = robot.fk(qf)
    anim = Animation(default_framerate=fps)
    for i in range(n_frames):
        with anim.at_frame(vis, i) as frame:
            for b in range(1, len(robot.body_names)):       # the chain's bodies, then mimic bodies
                frame[f"{ROOT}/robot/{robot.body_names[b]}"].set_transform(F[i, b])
    vis.set_animation(anim, play=True, repetitions=repetitions)
    return n_frames


FOV_DEG = 75.0                          # meshcat's default camera: its vertical field of view
VIEW_FROM = (1.25, -1.1, 0.95)          # the direction the camera looks from, toward the origin


def camera_position(robot: RobotModel) -> np.ndarray:
    """The camera's position along VIEW_FROM at the distance where the arm's reach sphere
    (reach_radius about joint 1's origin, inside the ball of reach + that origin's distance
    about the world origin, which meshcat's orbit camera aims at) just fits the vertical
    field of view: a small arm fills the picture as a large one does."""
    r = robot.reach_radius() + float(np.linalg.norm(robot.joint_origins[0][:3, 3]))
    u = np.asarray(VIEW_FROM, dtype=float)
    return u / np.linalg.norm(u) * (r / np.sin(np.radians(FOV_DEG) / 2))


def set_camera(vis, position):
    """Orbit camera at ``position`` (world, z up), looking at the world origin (meshcat's
    orbit controls always aim there), on a light background."""
    vis["/Background"].set_property("top_color", [0.96, 0.97, 0.98])
    vis["/Background"].set_property("bottom_color", [0.72, 0.76, 0.82])
    vis["/Cameras/default"].set_transform(np.eye(4))
    x, y, z = position
    # the camera object sits in a y-up frame rotated about x: world (x, y, z) = local (x, z, -y)
    vis["/Cameras/default/rotated/<object>"].set_property("position", [float(x), float(z), float(-y)])


def floor_size(robot: RobotModel) -> tuple[float, float]:
    """(half side, grid step) of the floor square: 0.7 of the arm's reach, in steps of 0.1 m
    (0.05 m for an arm reaching less than 0.6 m), at least two steps."""
    reach = robot.reach_radius()
    step = 0.1 if reach >= 0.6 else 0.05
    return max(2, round(0.7 * reach / step)) * step, step


def draw_floor(vis, half: float, step: float):
    """A light floor square at z = 0, 2 * half wide, with a grid ``step`` apart (meshcat's
    own 20 m grid hidden)."""
    import meshcat.geometry as mg
    vis["/Grid"].set_property("visible", False)
    floor = vis[f"{ROOT}/floor"]
    floor.set_object(mg.Box([2 * half, 2 * half, 0.002]), _material(0xdfe3e8))
    T = np.eye(4)
    T[2, 3] = -0.0012
    floor.set_transform(T)
    ticks = np.arange(-half, half + 1e-9, step)
    segs = []
    for x in ticks:
        segs += [(x, -half, 0.0), (x, half, 0.0), (-half, x, 0.0), (half, x, 0.0)]
    vis[f"{ROOT}/floor_grid"].set_object(mg.LineSegments(mg.PointsGeometry(np.array(segs, dtype=np.float32).T),
                                                         mg.LineBasicMaterial(color=0x9aa3ad)))


def populate(vis, robot: RobotModel, traj, obstacles=(), voxel_mm: float | None = None,
             fps: int = 30, repetitions: int = 1):
    """Draw everything of a trajectory into a visualizer; with ``voxel_mm``, also the
    obstacles' voxels in the grid of a database of that voxel edge (VoxelGrid.for_robot)."""
    vis[ROOT].delete()
    draw_floor(vis, *floor_size(robot))
    draw_robot(vis, robot, traj.q[0])
    draw_obstacles(vis, obstacles, VoxelGrid.for_robot(robot, voxel_mm) if voxel_mm is not None else None)
    draw_path(vis, robot, traj.q, np.radians(traj.waypoints_deg))
    set_camera(vis, camera_position(robot))
    animate(vis, robot, traj.t, traj.q, fps=fps, repetitions=repetitions)


def show(trajectory, scene=None, block: bool = True, voxel_mm: float | None = None,
         port: int | None = None, robot: RobotModel | None = None, obstacles=None, fps: int = 30,
         repetitions: int = 1, echo=print) -> str:
    """Show a trajectory (file path, dict or trajfile.TrajectoryFile) in a meshcat viewer and return its URL.

    Obstacles: ``obstacles`` if given, else those of ``scene`` (a scene file path), else the
    trajectory's own scene. ``voxel_mm``: also draw the voxels they occupy in the grid of a
    database of that voxel edge. With ``block`` it serves until Ctrl-C and then stops the
    server; without, the server stays up until ``close_all()`` or the process ends."""
    traj = read_trajectory(trajectory)
    robot = robot_for(traj, robot)
    if obstacles is None:
        obstacles, _ = scene_obstacles(scene, traj)
    v = open_viewer(port)
    try:
        populate(v.vis, robot, traj, obstacles, voxel_mm=voxel_mm, fps=fps, repetitions=repetitions)
    except BaseException:
        v.close()
        raise
    if echo:
        echo(f"meshcat viewer: {v.url}")
    if block:
        if echo:
            echo("serving; press Ctrl-C to stop")
        try:
            while v.proc.poll() is None:
                time.sleep(0.5)
        except KeyboardInterrupt:
            pass
        finally:
            v.close()
    return v.url


def viewer_for(url: str) -> Viewer | None:
    """The open viewer serving ``url`` (for tests and callers of show(block=False))."""
    for v in _OPEN:
        if v.url == url:
            return v
    return None
