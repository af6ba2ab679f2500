"""model.shapes.Shape: one type for robot geometry and obstacles. Its voxels, bounds,
growth, contact and its MuJoCo / meshcat / matplotlib forms, against independent truths
(python-fcl, trimesh, hand-computed extents, MuJoCo's own compiled model)."""

import fcl
import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from armdb.grid import VoxelGrid
from armdb.model.shapes import MeshData, Shape
from armdb.scene import Obstacle, grown

GRID = VoxelGrid(np.full(3, -0.2), 0.01, (40, 40, 40), "morton")


def mesh_data(m: trimesh.Trimesh) -> MeshData:
    return MeshData(np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64), bool(m.is_watertight))


def pose(rng, spread=0.05):
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    T[:3, 3] = rng.uniform(-spread, spread, 3)
    return T


def shapes(rng):
    torus = mesh_data(trimesh.creation.torus(major_radius=0.04, minor_radius=0.012, major_sections=20, minor_sections=10))
    return [Shape("sphere", pose(rng), [0.03, 0, 0]), Shape("box", pose(rng), [0.05, 0.03, 0.07]),
            Shape("cylinder", pose(rng), [0.02, 0.08, 0]), Shape("mesh", pose(rng), mesh=torus)]


def fcl_object(s: Shape):
    if s.kind == "sphere":
        g = fcl.Sphere(s.size[0])
    elif s.kind == "box":
        g = fcl.Box(*s.size)
    elif s.kind == "cylinder":
        g = fcl.Cylinder(s.size[0], s.size[1])
    else:
        g = fcl.BVHModel()
        g.beginModel(len(s.mesh.vertices), len(s.mesh.faces))
        g.addSubModel(s.mesh.vertices, s.mesh.faces.astype(np.int32))
        g.endModel()
    return fcl.CollisionObject(g, fcl.Transform(s.pose[:3, :3], s.pose[:3, 3]))


def surface_points(s: Shape, n=4000, seed=0) -> np.ndarray:
    """Points on the shape's surface, world frame (trimesh's primitives and sampling)."""
    if s.kind == "sphere":
        m = trimesh.creation.icosphere(4, radius=s.size[0])
    elif s.kind == "box":
        m = trimesh.creation.box(s.size)
    elif s.kind == "cylinder":
        m = trimesh.creation.cylinder(radius=s.size[0], height=s.size[1], sections=64)
    else:
        m = trimesh.Trimesh(s.mesh.vertices, s.mesh.faces)
    p = trimesh.sample.sample_surface(m, n, seed=seed)[0]
    return p @ s.pose[:3, :3].T + s.pose[:3, 3]


def test_aabb_and_bounding_radius_hold_the_surface(rng):
    for s in shapes(rng):
        p = surface_points(s)
        lo, hi = s.aabb()
        assert np.all(p >= lo - 1e-9) and np.all(p <= hi + 1e-9), s.kind
        assert np.all(np.isclose(p.min(axis=0), lo, atol=2e-3)) and np.all(np.isclose(p.max(axis=0), hi, atol=2e-3))
        assert np.linalg.norm(p - s.pose[:3, 3], axis=1).max() <= s.bounding_radius + 1e-9


def test_voxels_hold_every_surface_point_and_touch_the_shape(rng):
    for s in shapes(rng):
        ids = s.voxelize(GRID)
        idx = np.floor((surface_points(s) - GRID.origin) / GRID.edge).astype(int)
        assert np.isin(GRID.ids(idx), ids).all(), s.kind
        # every listed voxel touches the shape (python-fcl, boxes grown by FCL's tolerance)
        obj = fcl_object(s)
        e = GRID.edge + 2e-6
        for c in GRID.centers(ids):
            box = fcl.CollisionObject(fcl.Box(e, e, e), fcl.Transform(c))
            assert fcl.collide(obj, box, fcl.CollisionRequest(), fcl.CollisionResult()) or (
                s.kind == "mesh" and s.mesh.closed and trimesh.Trimesh(s.mesh.vertices, s.mesh.faces).contains(
                    [(c - s.pose[:3, 3]) @ s.pose[:3, :3]])[0]), s.kind


def test_grown_holds_every_point_within_the_margin(rng):
    m = 0.012
    for s in shapes(rng):
        g = s.grown(m)
        assert g.kind == s.kind and np.array_equal(g.pose, s.pose)
        # surface points pushed out by up to m along random directions stay in the grown voxels
        p = surface_points(s, 2000, seed=1)
        d = rng.normal(size=p.shape)
        p = p + m * rng.uniform(0, 1, (len(p), 1)) * d / np.linalg.norm(d, axis=1, keepdims=True)
        idx = np.floor((p - GRID.origin) / GRID.edge).astype(int)
        assert np.isin(GRID.ids(idx), g.voxelize(GRID)).all(), s.kind
        assert len(g.voxelize(GRID)) > len(s.voxelize(GRID))
        for q in p[:100]:                           # and every such point touches the grown shape
            assert g.touches(Shape("sphere", np.block([[np.eye(3), q[:, None]], [0, 0, 0, 1]]), [1e-6, 0, 0]))
    assert s.grown(0.0) is s


def test_touches_agrees_with_python_fcl(rng):
    agree = total = 0
    for _ in range(60):
        A, B = shapes(rng), shapes(rng)
        for a in A:
            for b in B:
                truth = fcl.collide(fcl_object(a), fcl_object(b), fcl.CollisionRequest(), fcl.CollisionResult()) > 0
                ours = a.touches(b)
                assert ours == b.touches(a)
                agree += ours == truth
                total += 1
                if truth:
                    assert ours, (a.kind, b.kind)
    assert agree >= 0.99 * total      # ours adds containment, which FCL's surface test misses


def test_containment_is_contact():
    box = mesh_data(trimesh.creation.box([0.1, 0.1, 0.1]))
    big = Shape("mesh", np.eye(4), mesh=box)
    assert big.touches(Shape("sphere", np.eye(4), [0.01, 0, 0]))
    far = np.eye(4)
    far[0, 3] = 0.2
    assert not big.touches(Shape("sphere", far, [0.01, 0, 0]))
    assert big.grown(0.15).touches(Shape("sphere", far, [0.01, 0, 0]))


def test_obstacles_are_shapes():
    ob = Obstacle("cylinder", np.array([0.1, 0.2, 0.3]), radius=0.05, height=0.2)
    s = ob.shape
    assert s.kind == "cylinder" and np.allclose(s.pose[:3, 3], [0.1, 0.2, 0.3]) and np.allclose(s.size, [0.05, 0.2, 0])
    g = grown([ob], 0.01)[0]
    assert np.allclose(g.shape.size, [0.06, 0.22, 0]) and g.arrays()[0] == 2
    assert grown([ob], 0.0)[0] is ob


def test_polygons_are_quads_on_the_mesh(rng):
    s = shapes(rng)[3]
    polys = s.polygons()
    assert all(p.shape == (4, 3) for p in polys)
    P = np.concatenate(polys)
    W = s.mesh.vertices @ s.pose[:3, :3].T + s.pose[:3, 3]
    assert np.abs(P[:, None, :] - W[None]).sum(axis=2).min(axis=1).max() < 1e-12   # every corner a vertex


def test_meshcat_objects(rng):
    pytest.importorskip("meshcat")
    import meshcat.geometry as mg
    for s in shapes(rng):
        geom, T = s.meshcat_object()
        want = {"sphere": mg.Sphere, "box": mg.Box, "cylinder": mg.Cylinder, "mesh": mg.TriangularMeshGeometry}
        assert isinstance(geom, want[s.kind])
        if s.kind == "cylinder":     # three.js cylinders run along y: T maps y to the shape's z
            np.testing.assert_allclose(T[:3, 1], s.pose[:3, 2], atol=1e-12)
        else:
            np.testing.assert_array_equal(T, s.pose)


def test_mujoco_geoms_match_the_shapes(rng):
    mujoco = pytest.importorskip("mujoco")
    spec = mujoco.MjSpec()
    S = shapes(rng)
    for k, s in enumerate(S):
        s.add_to_mujoco(spec, spec.worldbody, f"s{k}")
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    for k, s in enumerate(S):
        g = model.geom(f"s{k}")
        if s.kind != "mesh":           # MuJoCo re-centres meshes on their inertial frame
            np.testing.assert_allclose(data.geom_xpos[g.id], s.pose[:3, 3], atol=1e-12)
            np.testing.assert_allclose(data.geom_xmat[g.id].reshape(3, 3), s.pose[:3, :3], atol=1e-9)
            # MuJoCo's bounding-sphere radius of the geom: the shape's extent
            p = surface_points(s)
            np.testing.assert_allclose(model.geom_rbound[g.id], np.linalg.norm(p - data.geom_xpos[g.id], axis=1).max(),
                                       rtol=0.05)
        else:                          # the compiled mesh, posed, has the shape's vertices
            m = model.geom_dataid[g.id]
            V = model.mesh_vert[model.mesh_vertadr[m]:model.mesh_vertadr[m] + model.mesh_vertnum[m]]
            W = V @ data.geom_xmat[g.id].reshape(3, 3).T + data.geom_xpos[g.id]
            ours = s.mesh.vertices @ s.pose[:3, :3].T + s.pose[:3, 3]
            assert np.linalg.norm(ours[:, None] - W[None], axis=2).min(axis=1).max() < 1e-6


@pytest.mark.parametrize("kind, size", [("sphere", (0.1, 0, 0)), ("box", (0.1, 0.2, 0.3)), ("cylinder", (0.1, 0.4, 0))])
def test_bounding_radius_is_each_shapes_own(kind, size):
    s = Shape(kind, size=np.array(size, dtype=float))
    r = s.bounding_radius                          # kept on s, not on the shapes made from it
    g = s.grown(0.05)
    assert g.bounding_radius > r and s.bounding_radius == r
    assert g.bounding_radius == Shape(kind, size=g.size.copy()).bounding_radius
