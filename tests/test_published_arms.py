"""The arms of example-robot-data as published, end to end: their databases against an
independent mesh oracle (tests/oracle_mesh.py: pinocchio's FK, coal's BVH on the original
mesh files), armdb compare and armdb query with every path checked by that oracle at
0.5 deg, and armdb verify in MuJoCo with the meshes."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from armdb.cli import main
from armdb.db.build import build_database
from armdb.db.database import open_db
from armdb.model.robot import load_robot
from armdb.model.urdf import ModelChoices
from armdb.scene import Obstacle

from oracle_mesh import MeshOracle, compare_database
from test_urdf_model import PUBLISHED, erd

# a small grid per arm (tests; BENCHMARKS.md has the full ones)
GRIDS = {"so101": (40, 20), "ur5": (90, 40), "panda": (90, 40)}
ACM_SAMPLES = 2000


@pytest.fixture(scope="module", params=["so101", pytest.param("ur5", marks=pytest.mark.slow),
                                        pytest.param("panda", marks=pytest.mark.slow)])
def arm(request, tmp_path_factory):
    rel, tool, _, _ = PUBLISHED[request.param]
    urdf = erd() / rel
    choices = ModelChoices(tool=tool, acm_samples=ACM_SAMPLES)
    robot = load_robot(urdf, choices)
    step, voxel = GRIDS[request.param]
    path = tmp_path_factory.mktemp(request.param) / "db.h5"
    build_database(robot, step, voxel, path, progress=False)
    db = open_db(path, robot)
    oracle = MeshOracle(urdf, [erd().parent.parent], robot)      # the share/ folder holding the package
    yield request.param, urdf, robot, db, oracle, path
    db.close()


def test_database_has_no_false_negatives(arm, rng):
    name, _, robot, db, oracle, _ = arm
    r = compare_database(db, oracle, robot, rng)
    print(f"{name}: {r['pairs']} (configuration, obstacle) pairs, {r['oracle_contacts']} in contact by the oracle, "
          f"{r['false_negatives']} false negatives; OCQD false positives {r['false_positives']} = "
          f"{100 * r['fp_rate']:.1f} % of the {r['free_outside_scqd']} free pairs outside the SCQD")
    assert r["pairs"] >= 10_000 and r["oracle_contacts"] > 500
    assert r["false_negatives"] == 0


def test_self_collision_has_no_false_negatives(arm, rng):
    """SCQD against the oracle's contacts of the link pairs the ACM checks, and the floor."""
    name, _, robot, db, oracle, _ = arm
    checked = [(a, b) for a, b in _link_pairs(robot) if not robot.acm.allows(a, b)]
    geo = oracle.geom.geometryObjects
    ids = np.stack([rng.integers(0, k, 3000) for k in db.grid.shape], axis=1)
    fn = hits = 0
    for k in ids:
        T = oracle.pose(db.grid.config_rad(k))
        hit = oracle.below_floor(T)
        for i, gi in enumerate(geo):
            for j, gj in enumerate(geo):
                if i < j and (min(oracle.links[i], oracle.links[j]), max(oracle.links[i], oracle.links[j])) in checked:
                    res = oracle.coal.CollisionResult()
                    hit |= bool(oracle.coal.collide(gi.geometry, T[i], gj.geometry, T[j], oracle.req, res))
        hits += hit
        fn += hit and not db.scqd[tuple(k)]
    print(f"{name}: 3000 configurations, {hits} in self-collision or below the floor by the oracle, {fn} missed")
    assert fn == 0


def _link_pairs(robot):
    from armdb.model.compile import link_pairs
    return link_pairs(robot)


def _robot_args(name, urdf):
    return ["--urdf", str(urdf), "--tool", PUBLISHED[name][1], "--acm-samples", str(ACM_SAMPLES)]


@pytest.mark.slow
def test_compare_paths_are_collision_free(arm, tmp_path):
    name, urdf, robot, db, oracle, path = arm
    out = tmp_path / "compare.json"
    r = CliRunner().invoke(main, ["compare", "--scenes", "2", "--db", str(path), "--out", str(out),
                                  *_robot_args(name, urdf)])
    assert r.exit_code == 0, r.output
    res = json.loads(out.read_text())
    found = 0
    for row in res["scenes"]:
        obstacles = [Obstacle(o["type"], np.array(o["center"]), radius=o.get("radius", 0.0),
                              size=np.broadcast_to(np.asarray(o.get("size", 0.0), dtype=float), 3).copy())
                     for o in row["scene"]["obstacles"]]
        for pl in ("split", "rrt"):
            if row[pl]["ok"]:
                found += 1
                assert not oracle.hits_path(np.radians(row[pl]["waypoints_deg"]), obstacles), (name, pl)
    assert found >= 3


def test_query_and_verify_end_to_end(arm, tmp_path):
    name, urdf, robot, db, oracle, path = arm
    rng = np.random.default_rng(7)
    free = np.argwhere(~db.scqd)
    q = db.grid.config_rad(free)
    m = np.radians(5)                                   # off the joint limits (the servo deflects)
    inner = free[np.all((q > robot.lower + m) & (q < robot.upper - m), axis=1)]
    a, b = inner[rng.integers(len(inner))], inner[rng.integers(len(inner))]
    qa, qb = np.degrees(db.grid.config_rad(a)), np.degrees(db.grid.config_rad(b))
    scene = tmp_path / "scene.yaml"
    scene.write_text(json.dumps({"name": f"{name}-free", "obstacles": [],
                                 "start": {"joints_deg": qa.tolist()}, "goal": {"joints_deg": qb.tolist()}}))
    traj, wp = tmp_path / "traj.json", tmp_path / "path.json"
    r = CliRunner().invoke(main, ["query", str(scene), "--db", str(path), "--out", str(traj), "--path-out", str(wp),
                                  "--no-optimize", *_robot_args(name, urdf)])
    assert r.exit_code == 0, r.output
    d = json.loads(traj.read_text())
    assert d["model"]["tool_link"] == PUBLISHED[name][1]
    assert not oracle.hits_path(np.radians(json.loads(wp.read_text())["waypoints_deg"]), [])
    r = CliRunner().invoke(main, ["verify", str(traj)])
    assert r.exit_code == 0, r.output
    assert "contacts: none" in r.output and "result: ok" in r.output


def test_query_reaches_an_oriented_goal(arm, tmp_path):
    """A goal with its TCP orientation (the pose pinocchio gives a free grid configuration):
    the trajectory ends there by pinocchio's FK (1e-6 m, 1e-5 rad), Step 3 matched every
    joint after the third, and the path is free by the oracle."""
    from test_orientation import angle_between
    from test_urdf_model import pin_tcp
    name, urdf, robot, db, oracle, path = arm
    rng = np.random.default_rng(11)
    free = np.argwhere(~db.scqd)
    a, b = free[rng.integers(len(free))], free[rng.integers(len(free))]
    T = pin_tcp(urdf, robot, db.grid.config_rad(b)[None], PUBLISHED[name][1])[0]
    wxyz = np.roll(oracle.pin.Quaternion(T[:3, :3]).coeffs(), 1)     # pinocchio's (x, y, z, w)
    scene = tmp_path / "scene.yaml"
    scene.write_text(json.dumps({"name": f"{name}-oriented", "obstacles": [],
                                 "start": {"joints_deg": np.degrees(db.grid.config_rad(a)).tolist()},
                                 "goal": {"position": T[:3, 3].tolist(), "orientation": wxyz.tolist()}}))
    traj, wp = tmp_path / "traj.json", tmp_path / "path.json"
    r = CliRunner().invoke(main, ["query", str(scene), "--db", str(path), "--out", str(traj), "--path-out", str(wp),
                                  "--no-optimize", *_robot_args(name, urdf)])
    assert r.exit_code == 0, r.output
    p = json.loads(wp.read_text())
    assert np.asarray(p["grid_path"]).shape[1] == robot.dof
    q_end = np.array(json.loads(traj.read_text())["q"][-1])          # rad
    Te = pin_tcp(urdf, robot, q_end[None], PUBLISHED[name][1])[0]
    assert np.linalg.norm(Te[:3, 3] - T[:3, 3]) < 1e-6
    assert angle_between(Te[:3, :3], T[:3, :3]) < 1e-5
    assert not oracle.hits_path(np.radians(p["waypoints_deg"]), [])


def test_hull_only_self_contacts_are_told_from_mesh_contacts(arm):
    """MuJoCo collides meshes as their convex hulls. A self contact of two links that the
    oracle (coal on the original meshes) finds apart becomes a hull contact; one of two links
    the oracle finds touching stays a contact."""
    from armdb.verify.sim import Contact, hull_only_self_contacts
    name, _, robot, _, oracle, _ = arm
    rng = np.random.default_rng(11)
    links = sorted({l for l in oracle.links if l in robot.body_names[1:]})
    checked = [(a, b) for i, a in enumerate(links) for b in links[i + 1:] if not robot.acm.allows(a, b)]
    events, truth, Q = [], [], []
    for q in rng.uniform(robot.lower, robot.upper, (400, robot.dof)):
        touch = oracle.touching_links(q)
        hit = [p for p in checked if p in touch]
        a, b = hit[0] if hit and rng.random() < 0.5 else checked[int(rng.integers(len(checked)))]
        hit = [(a, b)] if (a, b) in touch else []
        t = float(len(Q))
        events.append(Contact(a, b, "self", t, t, 0.0, [0.0, 0.0, 0.0]))
        truth.append(bool(hit))
        Q.append(q)
    kept, hulls = hull_only_self_contacts(robot, events, np.arange(len(Q), dtype=float), np.array(Q))
    real = [e for e, t in zip(events, truth) if t]
    apart = [e for e, t in zip(events, truth) if not t]
    assert len(real) >= 5 and len(apart) >= 50, (len(real), len(apart))
    assert all(any(e is k for k in kept) for e in real)                 # a mesh contact is never a hull contact
    assert sum(any(e is h for h in hulls) for e in apart) >= 0.9 * len(apart)
