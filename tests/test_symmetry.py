"""Joint 1's symmetry: the q1-slice layout (one q1 slice stored, obstacles turned into it per
q1 value) against the full layout and against python-fcl on the real geometry."""

import math

import h5py
import numpy as np
import pytest
from click.testing import CliRunner

from armdb.cli import main
from armdb.db import open_db
from armdb.db.build import build, build_database
from armdb.db.store import seal_heaps
from armdb.db.symmetry import j1_axis, scqd_q1_invariant, turn_about_j1
from armdb.model.robot import MESH, load_robot
from armdb.scene import Obstacle

from _dbcompare import random_obstacles
from oracle import distance, link_objects, obj, obstacle_object, touches

STEP, VOXEL = 30, 30            # q1 = -160, -130, ..., 140: indices 3, 6, 9 are quarter turns from index 0


@pytest.fixture(scope="module")
def pair(robot, tmp_path_factory):
    d = tmp_path_factory.mktemp("sym")
    full = open_db(build_database(robot, STEP, VOXEL, d / "full.h5", progress=False), robot)
    sl = open_db(build_database(robot, STEP, VOXEL, d / "slice.h5", progress=False, layout="q1-slice", slice_index=0),
                 robot)
    yield full, sl
    full.close()
    sl.close()


@pytest.fixture(scope="module")
def slice20(robot, tmp_path_factory):
    p = build_database(robot, 20, 20, tmp_path_factory.mktemp("s20") / "s20.h5", progress=False, layout="q1-slice")
    with open_db(p, robot) as db:
        yield db


def test_turning_about_j1(robot):
    """W(t) turns the bodies above the base exactly as joint 1 does."""
    c, a = j1_axis(robot)
    assert np.allclose(a, [0, 0, 1]) and np.allclose(c[:2], 0)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.uniform(robot.lower, robot.upper)
        t = rng.uniform(-1, 1)
        q2 = q.copy()
        q2[0] += t
        W = turn_about_j1(robot, t)
        np.testing.assert_allclose(robot.fk(q2)[1:], W @ robot.fk(q)[1:], atol=1e-12)


def test_quarter_turns_give_the_full_layouts_rows(robot, pair):
    """Where q1 differs from the slice by a multiple of 90 degrees, the Cartesian voxel grid
    (its lines through J1's axis) turns into itself: the q1-slice layout must then give
    exactly the full layout's blocked grid, and the same SCQD everywhere."""
    full, sl = pair
    q1 = full.grid.values_deg[0]
    quarter = [k for k in range(len(q1)) if (q1[k] - q1[0]) % 90 == 0]
    assert quarter == [0, 3, 6, 9] and sl.layout.slice == 0 and sl.layout.scqd_invariant
    np.testing.assert_array_equal(sl.scqd, full.scqd)
    rng = np.random.default_rng(11)
    n_blocked = 0
    for _ in range(40):
        obs = random_obstacles(rng)
        a, b = full.ocqd_blocked(obs), sl.ocqd_blocked(obs)
        for k in quarter:
            np.testing.assert_array_equal(a[k], b[k], err_msg=f"q1 = {q1[k]:g} deg, {obs}")
        n_blocked += int(a[quarter].sum())
        np.testing.assert_array_equal(full.extract(obs).blocked[quarter], sl.extract(obs).blocked[quarter])
    assert n_blocked > 10000


def _posed_extras(i):
    import trimesh
    from armdb.scene.format import parse_obstacles
    ico = trimesh.creation.icosphere(subdivisions=1, radius=0.05)
    extra = [{"type": "box", "center": [0.3, -0.2, 0.4], "size": [0.2, 0.02, 0.1], "rpy_deg": [20, 35, 50]},
             {"type": "plane", "center": [0, 0, 0.95], "rpy_deg": [180, 0, 0]},
             {"type": "mesh", "vertices": (ico.vertices + [0.4, 0.3, 0.3]).tolist(), "faces": ico.faces.tolist()}]
    return list(parse_obstacles(extra[:1] + extra[1 + i % 2:2 + i % 2]))


def test_slice_extraction_crops_to_the_stored_rows_and_reports_the_obstacles_voxels(pair):
    """Turned primitives are voxelized only where the slice stores rows: the blocked grid is
    the uncropped one's; the voxels extract() reports are the obstacles' own (the full
    layout's), posed boxes, a half-space and a mesh included."""
    full, sl = pair
    cols = sl._columns
    assert (cols[:, 0] <= cols[:, 1]).any() and (cols[:, 0] > cols[:, 1]).any()
    rng = np.random.default_rng(12)
    cropped = 0
    for i in range(12):
        obs = random_obstacles(rng) + _posed_extras(i)
        cs = sl.extract(obs)
        prim = [o.shape for o in obs if o.kind in ("sphere", "box", "cylinder")]
        g1, v1 = sl._turned_voxels(prim)
        sl._columns = None
        try:
            g0, v0 = sl._turned_voxels(prim)
            want = sl.extract(obs).blocked
        finally:
            sl._columns = cols
        assert set(v1.tolist()) < set(v0.tolist())
        cropped += len(v0) - len(v1)
        np.testing.assert_array_equal(cs.blocked, want)
        got = cs.obstacle_voxels
        assert len(got) > 50
        np.testing.assert_array_equal(got, sl.obstacle_voxels(obs))
        np.testing.assert_array_equal(got, full.extract(obs).obstacle_voxels)
    assert cropped > 1000


def test_other_turns_differ_only_within_a_voxel_of_contact(robot, pair):
    """Elsewhere the two layouts quantize in differently turned voxel grids. Both block
    every configuration that touches an obstacle (python-fcl), and only configurations
    within one voxel diagonal of it; so where they differ, the arm does not touch and is
    at most sqrt(3) voxel edges away."""
    full, sl = pair
    rng = np.random.default_rng(12)
    diag = math.sqrt(3) * full.voxels.edge
    checked = 0
    for _ in range(12):
        obs = random_obstacles(rng)
        a, b = full.ocqd_blocked(obs), sl.ocqd_blocked(obs)
        diff = np.argwhere(a ^ b)
        oo = [obstacle_object(o) for o in obs]
        for ix in diff[rng.permutation(len(diff))[:40]]:
            links = [x for _, x in link_objects(robot, full.grid.config_rad(ix))]
            assert not any(touches(x, o) for x in links for o in oo), f"a contact at {ix} is missed"
            d = min(distance(x, o) for x in links for o in oo)
            assert d <= diag + 1e-6, f"{ix}: blocked {d * 1000:.1f} mm from every obstacle"
            checked += 1
    assert checked > 100


def _slice_contacts(robot, db, vox):
    """(layer23, layer45) local ids of the slice's configurations whose bodies 1-3 / 4..n
    touch voxel vox (python-fcl with either GJK solver, or coal), and those within 1e-5 m of it."""
    g = db.grid
    n23 = g.shape[3] * g.shape[4]
    idx = np.stack(np.meshgrid(*[np.arange(n) for n in g.shape[1:]], indexing="ij"), -1).reshape(-1, 4)
    q = g.config_rad(np.column_stack([np.full(len(idx), db.layout.slice), idx]))
    P = robot.chain.geom_poses(np.ascontiguousarray(q))
    lo, hi = db.voxels.box(vox)
    box = obj(1, hi - lo, np.block([[np.eye(3), ((lo + hi) / 2)[:, None]], [np.zeros((1, 3)), np.ones((1, 1))]]))
    want, near = (set(), set()), (set(), set())
    for gi, geo in enumerate(robot.geoms):
        if geo.body == 0:
            continue
        layer = 0 if geo.body <= 3 else 1
        close = np.linalg.norm(P[:, gi, :3, 3] - (lo + hi) / 2, axis=1) <= geo.bounding_radius + db.voxels.edge
        for cid in np.flatnonzero(close):
            o = obj(geo.kind, geo.size, P[cid, gi])
            key = int(cid) // n23 if layer == 0 else int(cid)
            if touches(o, box):
                want[layer].add(key)
            elif distance(o, box) <= 1e-5:
                near[layer].add(key)
    return want, near


def test_slice_occupancy_has_no_false_negatives_at_step_20(robot, slice20):
    """Voxels with rows and voxels with empty rows: every slice configuration python-fcl
    finds touching the voxel box is in its row; the row holds nothing else but contacts
    within 1e-5 m (the solvers answer either way that close)."""
    db = slice20
    rng = np.random.default_rng(5)
    ip45 = db.indptr["layer45"]
    ids = db.voxels.all_ids()
    full_rows = ids[np.diff(ip45)[ids] > 0]
    empty = ids[np.diff(ip45)[ids] == 0]
    # empty rows near the arm's reach, where a miss would matter
    c, _ = j1_axis(robot)
    centres = db.voxels.centers(empty)
    empty = empty[np.linalg.norm(centres - c, axis=1) < robot.reach_radius()]
    n_contacts = 0
    for vox in np.concatenate([rng.choice(full_rows, 12, replace=False), rng.choice(empty, 12, replace=False)]):
        want, near = _slice_contacts(robot, db, vox)
        for layer, name in enumerate(("layer23", "layer45")):
            got = set(db.rows(name, [vox]).tolist())
            assert want[layer] <= got, f"voxel {vox}: {name} misses {sorted(want[layer] - got)[:5]}"
            assert got <= want[layer] | near[layer], f"voxel {vox}: {name} has {sorted(got - want[layer])[:5]}"
            n_contacts += len(want[layer])
    assert n_contacts > 1000


def test_slice_layout_has_no_false_negatives_in_extraction(robot, slice20):
    """The whole query path at every q1: 2000 (configuration, obstacle) pairs near the arm."""
    from test_false_negatives import _obstacle_near_arm
    rng = np.random.default_rng(77)
    g = slice20.grid
    base = [obj(x.kind, x.size, x.pose) for x in robot.geoms if x.body == 0]
    hits = pairs = 0
    while pairs < 2000:
        i0 = np.array([rng.integers(n) for n in g.shape])
        o = _obstacle_near_arm(robot, rng, g.config_rad(i0))
        oo = obstacle_object(o)
        if o.center[2] < 0.02 or any(touches(oo, b) for b in base):
            continue
        blocked = slice20.ocqd_blocked([o])
        for ix in np.clip(i0 + rng.integers(-2, 3, size=(20, 5)), 0, np.array(g.shape) - 1):
            exact = any(touches(a, oo) for _, a in link_objects(robot, g.config_rad(ix)))
            assert blocked[tuple(ix)] or not exact, f"false negative: {o} at {ix.tolist()}"
            hits += exact
            pairs += 1
    assert hits > 200


def _robot_with_base(tmp_path, geometry, origin):
    """The shipped arm with its base cylinder replaced by ``geometry`` at ``origin``."""
    import shutil
    from pathlib import Path
    shipped = load_robot()
    old = '<collision>\n      <origin xyz="0 0 0.05" rpy="0 0 0"/>\n      <geometry><cylinder radius="0.07" length="0.1"/></geometry>'
    assert old in shipped.urdf_text
    new = f'<collision>\n      <origin xyz="{origin}" rpy="0 0 0"/>\n      <geometry>{geometry}</geometry>'
    p = tmp_path / "arm5.urdf"
    p.write_text(shipped.urdf_text.replace(old, new, 1))
    shutil.copy(Path(shipped.urdf_path).with_suffix(".limits.yaml"), tmp_path / "arm5.limits.yaml")
    return load_robot(p)


def test_scqd_of_an_asymmetric_base_is_kept_per_configuration(tmp_path):
    """A base box off J1's axis: its contacts with the upper arm depend on q1, so the slice
    layout stores the SCQD of every configuration - the full layout's."""
    r = _robot_with_base(tmp_path, '<box size="0.3 0.3 0.1"/>', origin="0.2 0 0.05")
    ok, why = scqd_q1_invariant(r)
    assert not ok and "base shape" in why
    a = open_db(build_database(r, 40, 60, tmp_path / "a.h5", progress=False), r)
    b = open_db(build_database(r, 40, 60, tmp_path / "b.h5", progress=False, layout="q1-slice"), r)
    assert not b.layout.scqd_invariant and b.f["scqd"].attrs["count"] == a.f["scqd"].attrs["count"]
    np.testing.assert_array_equal(a.scqd, b.scqd)
    per_q1 = a.scqd.reshape(a.grid.shape[0], -1).sum(axis=1)
    assert len(set(per_q1.tolist())) > 1          # it does depend on q1
    assert scqd_q1_invariant(load_robot())[0]


def test_format_3_names_its_layout_and_format_2_still_reads(robot, pair, tmp_path):
    full, sl = pair
    assert full.attrs["format"] == sl.attrs["format"] == "armdb.db/3"
    assert full.layout.kind == "full" and sl.attrs["layout"] == "q1-slice" and sl.attrs["q1_slice"] == 0
    r = CliRunner().invoke(main, ["info", str(sl.path)])
    assert r.exit_code == 0, r.output
    assert "layout      q1-slice (the OCQD of q1 = -160 deg, index 0" in r.output and "q1-invariant" in r.output
    # a fraction of the entries, and of their bytes in either storage (the indptrs, a row per
    # voxel in either layout, are the same size: in plain files, uncompressed)
    assert all(sl.f[f"{layer}/ids"].shape[0] * 5 < full.f[f"{layer}/ids"].shape[0] for layer in ("layer23", "layer45"))

    def ids_bytes(db):
        return sum(db.f[f"{layer}/ids"].id.get_storage_size() for layer in ("layer23", "layer45"))
    assert ids_bytes(sl) * 4 < ids_bytes(full)
    assert full.attrs["storage"] == sl.attrs["storage"] == "plain"
    assert sl.f["layer45/indptr"].id.get_storage_size() == full.f["layer45/indptr"].id.get_storage_size()
    # the same full file, as the previous format wrote it
    old = tmp_path / "old.h5"
    old.write_bytes(full.path.read_bytes())
    with h5py.File(old, "r+") as f:
        f.attrs["format"] = "armdb.db/2"
        del f.attrs["layout"]
    seal_heaps(old)
    obs = [Obstacle("box", np.array([0.3, 0.2, 0.3]), size=np.array([0.1, 0.2, 0.1]))]
    with open_db(old, robot) as db:
        assert db.layout.kind == "full"
        np.testing.assert_array_equal(db.extract(obs).blocked, full.extract(obs).blocked)


def test_slice_layout_builds_through_shards_and_resumes(robot, pair, tmp_path):
    _, sl = pair
    out = tmp_path / "r.h5"
    rep = build(robot, STEP, VOXEL, out, threads=2, progress=False, layout="q1-slice", slice_index=0, memory_budget=1)
    assert rep.sharded and rep.n_tasks == sl.grid.shape[1]
    from armdb.db.store import content_hash
    assert content_hash(out) == content_hash(sl.path)


def _robot_with_mimic(tmp_path, parent, leader):
    """The shipped arm with a small fin on ``parent`` turned by a mimic of ``leader``."""
    import shutil
    from pathlib import Path
    shipped = load_robot()
    fin = (f'<link name="fin"><collision><origin xyz="0.12 0 0.05" rpy="0 0 0"/><geometry><box size="0.02 0.02 0.02"/>'
           f'</geometry></collision></link><joint name="fin_joint" type="revolute"><parent link="{parent}"/>'
           f'<child link="fin"/><origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>'
           f'<limit lower="-3" upper="3" velocity="1" effort="1"/><mimic joint="{leader}"/></joint></robot>')
    p = tmp_path / "arm5.urdf"
    p.write_text(shipped.urdf_text.replace("</robot>", fin))
    shutil.copy(Path(shipped.urdf_path).with_suffix(".limits.yaml"), tmp_path / "arm5.limits.yaml")
    return load_robot(p)


@pytest.mark.parametrize("parent,leader,why", [("base_link", "joint1", "follows joint 1"),
                                               ("base_link", "joint2", "moves a body on the base"),
                                               ("link1", "joint2", None)])
def test_the_slice_layout_needs_joint_1_to_turn_every_moving_body(tmp_path, parent, leader, why):
    from armdb.db.symmetry import slice_applies
    from armdb.errors import DatabaseError
    r = _robot_with_mimic(tmp_path, parent, leader)
    assert len(r.mimic) == 1
    ok, reason = slice_applies(r)
    if why is None:
        assert ok
        return
    assert not ok and why in reason
    with pytest.raises(DatabaseError, match="--layout q1-slice does not apply to this robot") as e:
        build(r, 60, 100, tmp_path / "x.h5", progress=False, layout="q1-slice")
    assert "\n" not in str(e.value) and not (tmp_path / "x.h5").exists()


def _near_body(robot, db, rng, body, n):
    """n (obstacle, grid index) pairs: a 1-4 cm sphere or box centred in the AABB of one of
    ``body``'s shapes at a random grid configuration, clear of the floor and the base."""
    base = [obj(x.kind, x.size, x.pose) for x in robot.geoms if x.body == 0 and x.kind != MESH]
    out = []
    shapes = [g for g in robot.geoms if g.body == body]
    while len(out) < n:
        idx = np.array([rng.integers(k) for k in db.grid.shape])
        g = shapes[rng.integers(len(shapes))]
        lo, hi = g.shape.posed(robot.fk(db.grid.config_rad(idx))[body]).aabb()
        c = rng.uniform(lo, hi)
        o = (Obstacle("sphere", c, radius=float(rng.uniform(0.01, 0.04))) if rng.random() < 0.5 else
             Obstacle("box", c, size=rng.uniform(0.02, 0.08, 3)))
        if c[2] > 0.03 and not any(touches(obstacle_object(o), b) for b in base):
            out.append((o, idx))
    return out


def test_slice_layout_with_a_mimic_body_has_no_false_negatives(tmp_path):
    """A fin on link 1 turned by a mimic of joint 2 (a body J1 turns rigidly, moved by
    another joint): the q1-slice database blocks every configuration python-fcl finds
    touching an obstacle placed at the fin, at every q1, and the fin's own contacts count."""
    r = _robot_with_mimic(tmp_path, "link1", "joint2")
    fin = r.dof + 1
    db = open_db(build_database(r, STEP, VOXEL, tmp_path / "m.h5", progress=False, layout="q1-slice"), r)
    assert db.layout.sliced
    rng = np.random.default_rng(31)
    g = db.grid
    pairs = hits = fin_only = 0
    for o, i0 in _near_body(r, db, rng, fin, 60):
        oo = obstacle_object(o)
        blocked = db.extract([o]).blocked
        for ix in np.clip(i0 + rng.integers(-2, 3, size=(30, 5)), 0, np.array(g.shape) - 1):
            touching = {b for b, a in link_objects(r, g.config_rad(ix)) if touches(a, oo)}
            assert blocked[tuple(ix)] or not touching, f"false negative: {o} at {ix.tolist()}"
            hits += bool(touching)
            fin_only += touching == {fin}
            pairs += 1
    db.close()
    assert pairs == 1800 and hits > 200 and fin_only > 20


def test_slice_layout_of_a_published_mesh_arm_has_no_false_negatives(tmp_path, rng):
    """The SO-101 as published (meshes, its gripper held): the q1-slice database against an
    independent mesh oracle (pinocchio's FK, coal's BVH on the original mesh files), at every
    q1; the same pairs as tests/test_published_arms.py's full-layout check."""
    from armdb.db.symmetry import slice_applies
    from armdb.model.urdf import ModelChoices
    from oracle_mesh import MeshOracle, compare_database
    from test_urdf_model import PUBLISHED, erd
    rel, tool, _, _ = PUBLISHED["so101"]
    urdf = erd() / rel
    r = load_robot(urdf, ModelChoices(tool=tool, acm_samples=2000))
    assert r.has_meshes and r.held and slice_applies(r)[0]
    db = open_db(build_database(r, 40, 20, tmp_path / "so101.h5", progress=False, layout="q1-slice"), r)
    assert db.layout.sliced and not db.layout.scqd_invariant         # a mesh base: SCQD per configuration
    res = compare_database(db, MeshOracle(urdf, [erd().parent.parent], r), r, rng)
    db.close()
    print(f"so101 q1-slice: {res}")
    assert res["pairs"] >= 10_000 and res["oracle_contacts"] > 500
    assert res["false_negatives"] == 0


def test_finer_grids_get_the_q1_slice_layout_by_default(robot, tmp_path):
    """Adopted where it wins: grids finer than step 20 / voxel 20 build as q1-slice unless
    told (and the cache names them so); step 20 / voxel 20 and robots it does not apply to
    stay full."""
    from armdb.db.cache import default_db_path, default_layout
    assert default_layout(robot, 20, 20) == "full"
    assert default_layout(robot, 10, 20) == default_layout(robot, 20, 10) == "q1-slice"
    assert default_layout(_robot_with_mimic(tmp_path, "base_link", "joint1"), 10, 10) == "full"
    assert default_db_path(robot, 10, 10).name.endswith("-s10-v10-q1-slice.h5")
    assert default_db_path(robot, 20, 20).name.endswith("-s20-v20.h5")
    r = CliRunner().invoke(main, ["build", "--step", "90", "--voxel", "15", "--out", str(tmp_path / "d.h5"), "--quiet"])
    assert r.exit_code == 0, r.output
    with open_db(tmp_path / "d.h5", robot) as db:
        assert db.layout.sliced and db.attrs["format"] == "armdb.db/3"
    r = CliRunner().invoke(main, ["build", "--step", "90", "--voxel", "15", "--out", str(tmp_path / "f.h5"), "--quiet",
                                  "--layout", "full"])
    assert r.exit_code == 0, r.output
    with open_db(tmp_path / "f.h5", robot) as db:
        assert not db.layout.sliced
