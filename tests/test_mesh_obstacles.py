"""Mesh obstacles (type: mesh): files (STL, OBJ, PLY), scale and pose, their voxels
(surface and interior) against python-fcl and trimesh, and exact checks of the arm."""

import fcl
import numpy as np
import pytest
import trimesh

from armdb.cspace.exact import Checker
from armdb.errors import SceneError
from armdb.grid import VoxelGrid
from armdb.scene import parse_obstacles

from oracle import SOLVERS, link_objects


def touches(a, b) -> bool:
    """python-fcl contact by either GJK solver (each alone misses some shallow contacts)."""
    a, b = getattr(a, "fcl", a), getattr(b, "fcl", b)
    return any(fcl.collide(a, b, fcl.CollisionRequest(gjk_solver_type=s), fcl.CollisionResult()) > 0
               for s in SOLVERS)

GRID = VoxelGrid(np.array([-0.2, -0.2, -0.2]), 0.025, (16, 16, 16))
TOL = 2e-6


def _ring():
    """A closed, non-convex mesh (a thick ring), in millimetres."""
    return trimesh.creation.annulus(r_min=40.0, r_max=110.0, height=60.0, sections=24)


def _world(ob):
    """The obstacle's triangles in the world, as trimesh and as a python-fcl BVH."""
    V = ob.mesh.vertices @ ob.pose[:3, :3].T + ob.pose[:3, 3]
    tm = trimesh.Trimesh(V, ob.mesh.faces, process=False)
    bvh = fcl.BVHModel()
    bvh.beginModel(len(V), len(ob.mesh.faces))
    bvh.addSubModel(V, ob.mesh.faces.astype(np.int32))
    bvh.endModel()
    return tm, fcl.CollisionObject(bvh, fcl.Transform())


def _box(lo, hi, grow):
    return fcl.CollisionObject(fcl.Box(*(hi - lo + 2 * grow)), fcl.Transform(np.eye(3), 0.5 * (lo + hi)))


@pytest.mark.parametrize("suffix", ["stl", "obj", "ply"])
def test_mesh_file_voxels_match_fcl_and_trimesh(tmp_path, suffix):
    path = tmp_path / f"ring.{suffix}"
    _ring().export(path)
    (ob,) = parse_obstacles([{"type": "mesh", "file": path.name, "scale": 0.001, "center": [0.01, -0.02, 0.03],
                              "rpy_deg": [30, 40, 10]}], "s.yaml", tmp_path)
    assert ob.mesh.closed
    tm, surf = _world(ob)
    ids = GRID.all_ids()
    lo, hi = GRID.box(ids)
    inside = tm.contains(GRID.centers(ids))
    got = np.isin(ids, ob.shape.voxelize(GRID))
    for v in range(len(ids)):
        if got[v]:
            assert inside[v] or touches(_box(lo[v], hi[v], TOL), surf), ids[v]
        else:
            assert not inside[v] and not touches(_box(lo[v], hi[v], -TOL), surf), ids[v]
    assert inside.sum() > 20 and got.sum() > inside.sum()       # interior and surface voxels


def test_open_mesh_blocks_only_its_surface(tmp_path):
    m = trimesh.creation.box((0.2, 0.2, 0.2))
    m.update_faces(m.face_normals[:, 2] < 0.5)                   # no lid: not closed
    path = tmp_path / "cup.stl"
    m.export(path)
    (ob,) = parse_obstacles([{"type": "mesh", "file": str(path)}])
    assert not ob.mesh.closed
    tm, surf = _world(ob)
    ids = GRID.all_ids()
    lo, hi = GRID.box(ids)
    got = np.isin(ids, ob.shape.voxelize(GRID))
    for v in range(len(ids)):
        assert touches(_box(lo[v], hi[v], TOL if got[v] else -TOL), surf) == got[v], ids[v]


def test_mesh_checks_match_python_fcl(robot, rng, tmp_path):
    path = tmp_path / "ring.stl"
    _ring().export(path)
    hits = 0
    for _ in range(4):
        c = [float(x) for x in rng.uniform([-0.35, -0.35, 0.2], [0.35, 0.35, 0.45])]
        (ob,) = parse_obstacles([{"type": "mesh", "file": str(path), "scale": [0.0015, 0.001, 0.002], "center": c,
                                  "orientation": [float(x) for x in rng.normal(size=4)]}])
        tm, surf = _world(ob)
        q = rng.uniform(robot.lower, robot.upper, (30, robot.dof))
        got = Checker(robot, [ob], mode="sampled").obstacle_hits(q)
        F = [robot.fk(x) for x in q]
        want = [any(touches(a, surf) for _, a in link_objects(robot, x)) or
                tm.contains([(f[g.body] @ g.pose)[:3, 3] for g in robot.geoms if g.body > 0]).any()
                for x, f in zip(q, F)]
        np.testing.assert_array_equal(got, want)
        # the certified check bounds a mesh by its convex hull: conservative
        assert np.all(Checker(robot, [ob]).obstacle_hits(q)[want])
        hits += int(np.sum(want))
    assert 3 < hits < 117


@pytest.mark.parametrize("make, msg", [
    (lambda p: p.write_bytes(b"solid x\nendsolid x\n"), "no triangles|cannot read"),
    (lambda p: p.write_bytes(b"\x00garbage"), "cannot read|no triangles"),
    (lambda p: trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [[0, 1, 2]]).export(p), "nonzero area"),
    (lambda p: trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]],        # a flat tetrahedron
                               [[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]], process=False).export(p), "no volume"),
])
def test_bad_meshes_are_one_line(tmp_path, make, msg):
    p = tmp_path / "bad.stl"
    make(p)
    with pytest.raises(SceneError, match=msg) as e:
        parse_obstacles([{"type": "mesh", "file": p.name}], "s.yaml", tmp_path)
    assert "\n" not in str(e.value) and "obstacles[0]" in str(e.value)
    with pytest.raises(SceneError, match="cannot read"):
        parse_obstacles([{"type": "mesh", "file": "missing.stl"}], "s.yaml", tmp_path)


def test_inline_vertices_on_no_triangle_are_dropped(robot):
    """A stray inline vertex bounds nothing: the mesh is the one without it, as trimesh
    reads the same mesh from a file, and the checker's clearance is the one without it
    (the stray vertex lies nearer the arm than the triangle)."""
    tri = [[0.30, -0.05, 0.10], [0.40, 0.05, 0.10], [0.30, 0.05, 0.25]]
    stray = [0.05, 0.0, 0.45]
    (a,) = parse_obstacles([{"type": "mesh", "vertices": [stray] + tri, "faces": [[1, 2, 3]]}])
    (b,) = parse_obstacles([{"type": "mesh", "vertices": tri, "faces": [[0, 1, 2]]}])
    np.testing.assert_array_equal(a.mesh.vertices, np.array(tri))
    np.testing.assert_array_equal(a.mesh.faces, [[0, 1, 2]])
    m = trimesh.Trimesh(np.array([stray] + tri), [[1, 2, 3]])        # trimesh's own processing
    np.testing.assert_array_equal(m.vertices, a.mesh.vertices)
    q = np.zeros((1, robot.dof))
    ca, cb = Checker(robot, [a]).clearance(q), Checker(robot, [b]).clearance(q)
    np.testing.assert_array_equal(ca, cb)
