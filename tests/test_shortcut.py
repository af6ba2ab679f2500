"""The shortcut stage (armdb.plan.shortcut, options.shortcut): every edge of a shortcut path
free by the pinocchio + coal oracle at 0.25 deg with the margin kept, never longer in
TCP path length (pinocchio's forward kinematics of the URDF) nor in the objective (TCP +
TCP_PER_RAD * joint length), start and goal unchanged, the clearance report on the shortcut path; hand-made cases (a free
straight line gives exactly start -> goal, an obstacle in the middle keeps a detour, corner
cuts and the relax pass pull a deep detour in toward the obstacle, a straight edge with a
longer TCP path is refused); the paper's Table 6 and Table 7 runs keep the unshortened paths."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from armdb.cli import main
from armdb.cspace.exact import REPORT_TIGHT_M, Checker
from armdb.errors import ArmdbError
from armdb.pipeline import path_clearance, plan_path
from armdb.pipeline.trajectory import joint_length
from armdb.plan.shortcut import TCP_PER_RAD, shortcut_path
from armdb.plan.validate import path_collisions, tcp_path_length
from armdb.scene import load_scene, parse_obstacles

from oracle import PinOracle, polyline_samples

pytest.importorskip("pinocchio")

MARGIN = 0.01
QA = np.radians([-60, 30, -30, 0, 0.0])
QB = np.radians([60, 30, -30, 0, 0.0])
DETOUR = np.radians([0, -30, -30, 0, 0.0])      # the arm lowered: clear of the box below
BOX = [{"type": "box", "center": [0.2, 0.0, 1.206], "size": 0.1}]    # the TCP at q1 = 0 on the straight move
FAR = [{"type": "sphere", "center": [0.0, 0.0, 1.6], "radius": 0.05}]  # above the arm's reach
TCP_SAMPLING_M = 1e-3       # m: sampled at 1 and at 0.25 deg, these paths' TCP lengths differ by < 3e-4 m


def _certs(checker, qs):
    certs = np.full((2, len(qs) - 1), np.nan)
    edges, vert = path_collisions(checker, qs, np.radians(1.0), None, certs)
    assert not (edges.any() or vert.any())           # the premise: a validated path
    return certs


def _oracle_ok(robot, obstacles, qs):
    hit, clear = PinOracle(robot.urdf_path, parse_obstacles(obstacles)).polyline(qs, 0.25)
    return not hit.any() and clear.min() >= MARGIN - 1e-6, clear.min()


def _pin_tcp(robot, qs, step_deg=0.25):
    """The TCP's path length (m) along the polyline qs sampled <= step_deg, and its positions:
    pinocchio's forward kinematics of the URDF to the tool frame."""
    import pinocchio as pin
    model = pin.buildModelFromUrdf(str(robot.urdf_path), mimic=True)
    data, fid = model.createData(), model.getFrameId(robot.tool_link)
    P = []
    for q in polyline_samples(qs, step_deg):
        pin.framesForwardKinematics(model, data, q)
        P.append(data.oMf[fid].translation.copy())
    P = np.array(P)
    return float(np.linalg.norm(np.diff(P, axis=0), axis=1).sum()), P


def _zigzag(points_per_edge=4):
    """QA -> DETOUR -> QB with extra vertices on each edge, each pulled 5 deg off it in q3."""
    out = [QA]
    for a, b in ((QA, DETOUR), (DETOUR, QB)):
        for t in np.linspace(0, 1, points_per_edge + 1)[1:]:
            q = a + t * (b - a)
            if t < 1:
                q = q + np.radians([0, 0, 5, 0, 0]) * (1 if int(t * 8) % 2 else -1)
            out.append(q)
    return np.array(out)


def test_free_straight_line_gives_exactly_start_to_goal(robot):
    ch = Checker(robot, parse_obstacles(FAR), margin=MARGIN)
    qs = _zigzag()
    qs2, certs, info = shortcut_path(ch, qs, _certs(ch, qs), tries=20, max_step_rad=None)
    assert qs2.shape == (2, 5)
    np.testing.assert_array_equal(qs2[0], QA)
    np.testing.assert_array_equal(qs2[1], QB)
    assert certs.shape == (2, 1) and certs[0, 0] >= MARGIN
    assert info["points_before"] == len(qs) and info["points_after"] == 2
    # re-densified: six equal 20-deg pieces of the same line, ends bit for bit
    qs3, certs3, _ = shortcut_path(ch, qs, _certs(ch, qs), tries=20, max_step_rad=np.radians(20))
    np.testing.assert_allclose(qs3, np.linspace(QA, QB, 7), atol=1e-12)
    assert qs3[0] is not QA and np.array_equal(qs3[0], QA) and np.array_equal(qs3[-1], QB)
    assert certs3.shape == (2, 6) and (certs3[0] >= MARGIN).all()
    assert _oracle_ok(robot, FAR, qs3)[0]
    # the pieces' certificates are their own: each bounds the oracle's clearance along its piece
    po = PinOracle(robot.urdf_path, parse_obstacles(FAR))
    for k in range(6):
        assert certs3[0, k] <= po.polyline(qs3[k:k + 2], 0.25)[1].min() + 1e-9


def test_obstacle_in_the_middle_keeps_a_detour(robot):
    obstacles = parse_obstacles(BOX)
    ch = Checker(robot, obstacles, margin=MARGIN)
    assert not ch.certify_edges(QA[None], QB[None]).ok[0]
    assert PinOracle(robot.urdf_path, obstacles).polyline([QA, QB], 0.25)[0].any()   # the straight move hits
    qs = _zigzag()
    certs = _certs(ch, qs)
    for tries in (0, 50):
        out, c, info = shortcut_path(ch, qs, certs, tries=tries, max_step_rad=np.radians(30))
        assert len(out) >= 3 and np.array_equal(out[0], QA) and np.array_equal(out[-1], QB)
        assert joint_length(out) < joint_length(qs)
        assert np.linalg.norm(out[1:-1] - QA, axis=1).min() > 0          # not the straight line
        ok, smallest = _oracle_ok(robot, BOX, out)
        assert ok, smallest
        assert np.abs(np.diff(out, axis=0)).max() <= np.radians(30) + 1e-12
        # each certificate is its own edge's: a lower bound of the oracle's clearance along it
        po = PinOracle(robot.urdf_path, obstacles)
        for k in range(len(out) - 1):
            assert c[0, k] <= po.polyline(out[k:k + 2], 0.25)[1].min() + 1e-9
        assert info["joint_length_after_rad"] == pytest.approx(joint_length(out))
    assert info["random_accepted"] > 0


def test_cuts_and_relax_pull_a_deep_detour_toward_the_obstacle(robot):
    """QA -> DEEP -> QB around the box: no straight join is free (tries 0: greedy, corner
    cuts and relax only), so the detour stays, cut at its corner and moved up toward the box
    (the TCP's lowest point rises): a shorter TCP path by pinocchio, and a shorter joint
    path. Each certificate's clearance bounds the oracle's along its own edge (the pieces
    a cut leaves of an edge keep the edge's)."""
    deep = np.radians([0, -60, -30, 0, 0.0])
    obstacles = parse_obstacles(BOX)
    ch = Checker(robot, obstacles, margin=MARGIN)
    qs = np.array([QA, deep, QB])
    out, c, info = shortcut_path(ch, qs, _certs(ch, qs), tries=0, max_step_rad=None)
    assert len(out) >= 3 and info["corner_cuts"] > 0 and info["relax_moves"] > 0
    (l_in, p_in), (l_out, p_out) = _pin_tcp(robot, qs), _pin_tcp(robot, out)
    assert l_out < l_in - 0.05 and p_out[:, 2].min() > p_in[:, 2].min() + 0.05
    assert info["tcp_length_after_m"] == pytest.approx(l_out, abs=1e-3)
    assert joint_length(out) < joint_length(qs)
    ok, smallest = _oracle_ok(robot, BOX, out)
    assert ok, smallest
    po = PinOracle(robot.urdf_path, obstacles)
    for k in range(len(out) - 1):
        assert MARGIN - 1e-9 <= c[0, k] <= po.polyline(out[k:k + 2], 0.25)[1].min() + 1e-9
    assert (c[1] >= c[0]).all()           # a distance seen on an edge (inf: none) is no less than its bound


def test_a_straight_edge_with_a_longer_tcp_path_is_refused(robot):
    """Base turned 300 deg with the arm out (the TCP sweeps a 4.5 m arc) against the same
    via the arm upright (the TCP near the base's axis): the straight edge is shorter in
    joint space, longer for the TCP (both by pinocchio), so the path keeps a vertex."""
    qa, qb = np.radians([-150, 60, 0, 0, 0.0]), np.radians([150, 60, 0, 0, 0.0])
    qs = np.array([qa, np.zeros(5), qb])
    assert joint_length([qa, qb]) < joint_length(qs)
    assert _pin_tcp(robot, [qa, qb])[0] > _pin_tcp(robot, qs)[0] + 1.0
    ch = Checker(robot, parse_obstacles(FAR), margin=MARGIN)
    assert ch.certify_edges(qa[None], qb[None]).ok[0]                 # the straight edge is free
    out, _, info = shortcut_path(ch, qs, _certs(ch, qs), tries=50, max_step_rad=None)
    assert len(out) >= 3 and np.array_equal(out[0], qa) and np.array_equal(out[-1], qb)
    (l_in, _), (l_out, _) = _pin_tcp(robot, qs), _pin_tcp(robot, out)
    assert l_out <= l_in + 1e-6
    assert l_out + TCP_PER_RAD * joint_length(out) <= l_in + TCP_PER_RAD * joint_length(qs) + 1e-6
    assert _oracle_ok(robot, FAR, out)[0]


def test_sampled_checks_keep_the_validated_path(robot, db20, family_files):
    """With collision_check sampled the grid planners' paths are not shortcut (samples of a
    grazing edge could miss an obstacle's corner): the path is the validated one."""
    sc = load_scene(family_files[0])
    opts = {"collision_check": "sampled", "fallback": "none"}
    on = plan_path(robot, db20, sc, opts)
    off = plan_path(robot, db20, sc, {**opts, "shortcut": False})
    np.testing.assert_array_equal(on.waypoints_rad, off.waypoints_rad)
    assert "certified" in on.info["shortcut"]["skipped"] and "shortcut" not in on.timings
    with pytest.raises(ValueError, match="certifies motions"):
        shortcut_path(Checker(robot, (), mode="sampled"), _zigzag(), None, 10, None)


@pytest.fixture(scope="module")
def family_files(robot, tmp_path_factory):
    from armdb.experiments.scenegen import generate, write_scenes
    d = tmp_path_factory.mktemp("shortcut-families")
    write_scenes(generate(robot, ["table_pick", "bookshelf_small", "box"], 2, seed=3), d)
    return sorted(d.glob("*.yaml"))


@pytest.mark.parametrize("planner", ["split", "rrt"])
def test_shortcut_paths_against_the_oracle(robot, db20, family_files, planner):
    """Planned with and without the shortcut: same ends, never a longer TCP path nor
    objective (TCP + TCP_PER_RAD * joint length), free by the oracle with the margin, and
    the clearance report and TCP length of the path returned."""
    shorter = planned = 0
    for f in family_files:
        sc = load_scene(f)
        try:
            off = plan_path(robot, db20, sc, {"shortcut": False, "fallback": "none"}, planner=planner)
        except ArmdbError:
            continue
        on = plan_path(robot, db20, sc, {"fallback": "none"}, planner=planner)
        planned += 1
        w, w0 = on.waypoints_rad, off.waypoints_rad
        assert np.array_equal(w[0], w0[0]) and np.array_equal(w[-1], w0[-1])
        assert np.array_equal(w[0], on.start.q) and np.array_equal(w[-1], on.goal.q)
        assert np.array_equal(on.grid_path, off.grid_path) and on.info["shortcut"]["points_before"] == len(w0)
        assert on.ee_length <= off.ee_length + 1e-6
        assert on.ee_length + TCP_PER_RAD * joint_length(w) <= off.ee_length + TCP_PER_RAD * joint_length(w0) + 1e-6
        shorter += on.ee_length < off.ee_length - 1e-6
        hit, clear = PinOracle(robot.urdf_path, sc.obstacles).polyline(w, 0.25)
        assert not hit.any() and clear.min() >= MARGIN - 1e-6, f.name
        rep = on.clearance
        assert rep["certified"] and MARGIN - 1e-9 <= rep["certified_m"] <= clear.min() + 1e-9
        fresh = path_clearance(Checker(robot, sc.obstacles, margin=MARGIN), w)
        assert abs(fresh["certified_m"] - rep["certified_m"]) <= 2 * REPORT_TIGHT_M
        assert on.ee_length == pytest.approx(tcp_path_length(robot, w))
        assert "shortcut" in on.timings and "shortcut" not in off.timings
    assert planned >= 3 and shorter >= planned - 1


def test_core_passes_equal_the_numpy_reference(robot, db20, family_files):
    """Passes 1-4 run in the core (cpp/shortcut.cpp); on the split's validated paths of the
    paper scenes and 20 Table 6 scenes they give what the numpy passes they replaced give
    (tests/shortcut_reference.py, run with the same checker): the same vertex count, cuts,
    relax moves and pieces kept for re-densifying, the vertices and TCP lengths within 1e-9
    (the Jacobian's pseudo-inverse is Eigen's SVD there, LAPACK's here), most bit for bit,
    and the same configurations evaluated where they are."""
    from armdb.experiments.compare import random_scene
    from armdb.plan import shortcut as sc_mod
    from shortcut_reference import passes
    rng = np.random.default_rng(3)
    scenes = [load_scene(f) for f in family_files] + [random_scene(robot, db20, rng, i)[0] for i in range(20)]
    step, split = np.radians(1.0), np.radians(60.0)
    compared = exact = 0
    for scene in scenes:
        try:
            res = plan_path(robot, db20, scene, {"shortcut": False, "fallback": "none"})
        except ArmdbError:
            continue
        P = res.waypoints_rad
        if len(P) <= 2:
            continue
        ch = Checker(robot, scene.obstacles, margin=MARGIN)
        C = _certs(ch, P)
        edges = sc_mod._Edges(ch, step, split)
        L = edges.tcp(P[:-1], P[1:])
        l_goal = float(edges.tcp(P[:1], P[-1:])[0])
        n0 = ch.n_checks
        Pc, Cc, Lc, cuts, moves = sc_mod._passes(edges, P, C, L, l_goal)
        n_core = ch.n_checks - n0
        n0 = ch.n_checks
        Pr, Cr, Lr, cuts_r, moves_r, parts_r = passes(ch, P, C, L, l_goal, step, split)
        n_ref = ch.n_checks - n0
        compared += 1
        assert Pc.shape == Pr.shape and (cuts, moves) == (cuts_r, moves_r)
        assert set(edges.parts) == set(parts_r)
        np.testing.assert_allclose(Pc, Pr, rtol=0, atol=1e-9)
        np.testing.assert_allclose(Lc, Lr, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(Pc[0], P[0])
        np.testing.assert_array_equal(Pc[-1], P[-1])
        if np.array_equal(Pc, Pr):
            exact += 1
            assert n_core == n_ref
            np.testing.assert_array_equal(Cc, Cr)
    assert compared >= 15 and exact >= compared // 2


def test_core_densify_equals_the_python_one(robot, db20, family_files):
    """With no random shortcuts the core re-densifies after its passes (cpp/shortcut.cpp's
    densify); on the split's validated paths of the paper scenes and 20 Table 6 scenes, and
    on straight two-vertex edges, that is bit for bit ``_densify`` (which runs after random
    shortcuts) applied to the passes' result: vertices, certificates, TCP lengths and the
    configurations evaluated."""
    from armdb.experiments.compare import random_scene
    from armdb.plan import shortcut as sc_mod
    rng = np.random.default_rng(5)
    scenes = [load_scene(f) for f in family_files] + [random_scene(robot, db20, rng, i)[0] for i in range(20)]
    step, split = np.radians(1.0), np.radians(60.0)
    paths = []
    for scene in scenes:
        try:
            res = plan_path(robot, db20, scene, {"shortcut": False, "fallback": "none"})
        except ArmdbError:
            continue
        paths.append((scene.obstacles, res.waypoints_rad))
    free = Checker(robot, (), margin=MARGIN)
    straight = 0
    while straight < 4:                              # free straight edges, longer than the split
        qa = rng.uniform(robot.lower, robot.upper)
        qb = np.clip(qa + rng.normal(0, 1.5, robot.dof), robot.lower, robot.upper)
        if np.abs(qb - qa).max() > split and free.certify_edges(qa, qb).ok[0]:
            paths.append(((), np.stack([qa, qb])))
            straight += 1
    split_edges = compared = 0
    for obstacles, P in paths:
        runs = []
        for core in (False, True):
            ch = Checker(robot, obstacles, margin=MARGIN)
            C = _certs(ch, P)
            edges = sc_mod._Edges(ch, step, split)
            L = edges.tcp(P[:-1], P[1:])
            l_goal = float(edges.tcp(P[:1], P[-1:])[0])
            n0 = ch.n_checks
            out = sc_mod._passes(edges, P, C, L, l_goal, densify=core)[:3]
            if not core:
                split_edges += int((np.abs(np.diff(out[0], axis=0)).max(axis=1) > split).sum())
                out = sc_mod._densify(edges, *out)
            runs.append(out + (ch.n_checks - n0, edges.n_edges))
        (Pp, Cp, Lp, np_, ep), (Pc, Cc, Lc, nc, ec) = runs
        np.testing.assert_array_equal(Pc, Pp)
        np.testing.assert_array_equal(Cc, Cp)
        np.testing.assert_array_equal(Lc, Lp)
        assert (nc, ec) == (np_, ep)
        compared += 1
    assert compared >= 20 and split_edges >= 5, (compared, split_edges)


def test_tcp_path_never_longer_against_pinocchio(robot, db20, family_files):
    """The split's validated paths shortcut directly: the TCP path length by pinocchio at
    0.25 deg never grows, nor the objective (TCP + TCP_PER_RAD * joint length; the stage
    measures at 1 deg: sampling differences are far below TCP_SAMPLING_M), the TCP path
    shrinks on most scenes, and every edge is free by the oracle."""
    shorter = done = 0
    for i, f in enumerate(family_files):
        sc = load_scene(f)
        try:
            off = plan_path(robot, db20, sc, {"shortcut": False, "fallback": "none"}, seed=i)
        except ArmdbError:
            continue
        ch = Checker(robot, sc.obstacles, margin=MARGIN)
        w0 = off.waypoints_rad
        out, c, info = shortcut_path(ch, w0, _certs(ch, w0), tries=50, max_step_rad=np.radians(60), seed=i)
        l0, l1 = _pin_tcp(robot, w0)[0], _pin_tcp(robot, out)[0]
        assert l1 <= l0 + TCP_SAMPLING_M, (f.name, l0, l1)
        assert info["tcp_length_after_m"] <= info["tcp_length_before_m"] + 1e-6
        assert l1 + TCP_PER_RAD * joint_length(out) <= l0 + TCP_PER_RAD * joint_length(w0) + TCP_SAMPLING_M
        shorter += l1 < l0 - 1e-3
        hit, clear = PinOracle(robot.urdf_path, sc.obstacles).polyline(out, 0.25)
        assert not hit.any() and clear.min() >= MARGIN - 1e-6, f.name
        assert c is not None and (c[0] >= MARGIN - 1e-9).all()
        done += 1
    assert done >= 4 and shorter >= done - 1


def test_trajectories_through_shortcut_paths(robot, db20_path, family_files):
    """End to end: the trajectory stage fits the shortcut path (few waypoints, long edges
    split at 60 deg; or kept long) and certifies the spline; the oracle agrees at 0.25 deg."""
    from armdb.pipeline import DatabaseSource, QueryRequest, query
    from oracle import spline_samples
    done = 0
    for f in family_files[:3]:
        for opts in ({}, {"shortcut_max_step_deg": None}):
            try:
                q = query(f, QueryRequest(options={"fallback": "none", **opts},
                                          database=DatabaseSource(db=str(db20_path))), robot=robot)
            except ArmdbError:
                continue
            tr = q.trajectory
            np.testing.assert_array_equal(tr.input_waypoints, q.path.waypoints_rad)
            assert q.path.info.get("shortcut") and q.data["metrics"]["certified"]
            _, Q = spline_samples(tr.knots, tr.ctrl, 0.25)
            hit, clear = PinOracle(robot.urdf_path, q.scene.obstacles).evaluate(Q)
            assert not hit.any() and clear.min() >= MARGIN - 1e-6
            done += 1
    assert done >= 4


def test_shortcut_option_is_listed_and_checked(tmp_path):
    r = CliRunner().invoke(main, ["query", "--list-options"])
    assert r.exit_code == 0 and "shortcut (default true)" in r.output and "shortcut_max_step_deg" in r.output
    bad = CliRunner().invoke(main, ["query", "x.yaml", "--option", "shortcut=3"])
    assert bad.exit_code == 2 and "--option shortcut=3: must be true or false" in bad.output
    assert "Traceback" not in bad.output


def test_table6_and_table7_run_the_paper_method(robot, db20):
    """compare's paths are the unshortened ones plan_path gives with shortcut off; the
    Table 7 runner passes shortcut off to run_query."""
    from armdb.experiments.compare import PAPER_METHOD, random_scene, run_compare
    from armdb.experiments.table7 import default_runner
    out = run_compare(robot, db20, 3, seed=1)
    assert out["options"] == {}
    rng = np.random.default_rng(1)
    differs = 0
    for i, row in enumerate(out["scenes"]):
        scene, cspace = random_scene(robot, db20, rng, i)
        assert scene.raw == row["scene"]
        for pl in ("split", "rrt"):
            if not row[pl]["ok"]:
                continue
            off = plan_path(robot, cspace, scene, {"shortcut": False}, planner=pl, seed=1 + i)
            np.testing.assert_array_equal(np.degrees(off.waypoints_rad).round(9), row[pl]["waypoints_deg"])
            assert off.ee_length == row[pl]["ee_length_m"] and off.n_checks == row[pl]["n_checks"]
            on = plan_path(robot, cspace, scene, {}, planner=pl, seed=1 + i)
            differs += on.ee_length < off.ee_length - 1e-6
    assert differs >= 1                      # the pin matters: shortcut on changes some path
    assert PAPER_METHOD == {"shortcut": False} and default_runner().keywords == {"options": PAPER_METHOD}
    json.dumps(out)


def test_bench_rows_with_and_without_the_shortcut(robot, db20, family_files):
    """--shortcut both: each grid planner's row with the shortcut and NAME_noshortcut
    without it, each the path plan_path gives with that setting."""
    from armdb.experiments.planner_bench import format_bench, label, run_bench, variants
    assert variants(("split", "ompl"), "both") == [("split", "split", {"shortcut": True}),
                                                   ("split_noshortcut", "split", {"shortcut": False}),
                                                   ("ompl", "ompl", {})]
    assert variants(("rrt",), "off") == [("rrt", "rrt", {"shortcut": False})]
    assert label("split_noshortcut") == "3-2 split (no sc)"
    with pytest.raises(ArmdbError, match="shortcut must be one of on, off, both"):
        variants(("split",), "maybe")
    out = run_bench(robot, db20, family_files[:2], ("split",), independent=False, shortcut="both")
    assert out["planners"] == ["split", "split_noshortcut"] and "(no sc)" in format_bench(out)
    for row, f in zip(out["scenes"], family_files[:2]):
        for key, on in (("split", True), ("split_noshortcut", False)):
            if row[key]["ok"]:
                p = plan_path(robot, db20, load_scene(f), {"fallback": "none", "shortcut": on},
                              seed=family_files.index(f))
                assert row[key]["tcp_length_m"] == p.ee_length and row[key]["points"] == len(p.waypoints_rad)
