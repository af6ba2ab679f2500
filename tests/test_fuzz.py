"""Bad input, property-based: damaged database files and malformed or adversarial scenes.

Every case must end in a one-line error (DatabaseError / SceneError; on the command line
exit code 2 and one `error: ...` line, no traceback) or in a correct result; nothing is
written half-way.
"""

import hashlib
import math
import shutil
import subprocess
import sys

import h5py
import numpy as np
import pytest
import yaml
from click.testing import CliRunner
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st
from hypothesis.control import currently_in_test_context

from armdb.cli import main
from armdb.db import build_database, open_db
from armdb.db.store import FORMAT, content_hash
from armdb.errors import ArmdbError, DatabaseError

FUZZ = settings(max_examples=40, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


def _one_error_line(text: str) -> str:
    lines = [l for l in text.splitlines() if l.strip()]
    assert lines, "no error message"
    errs = [l for l in lines if l.startswith("error: ")]
    assert len(errs) == 1 and lines[-1] == errs[0], text
    return errs[0]


def _clean(result):
    """A CliRunner result ended without a traceback."""
    assert result.exception is None or isinstance(result.exception, SystemExit), repr(result.exception)
    assert "Traceback" not in result.output


# ---------------------------------------------------------------------------------------
# damaged database files
# ---------------------------------------------------------------------------------------

class Pristine:
    def __init__(self, path, robot):
        self.path, self.robot = path, robot
        self.raw = path.read_bytes()
        self.hash = content_hash(path)
        with open_db(path, robot) as db:
            self.grid = [v.copy() for v in db.grid.values_deg]
            self.step = db.grid.step_deg
            self.vox = (db.voxels.origin.copy(), db.voxels.edge, db.voxels.shape)
            self.scqd = db.scqd.copy()
            n = db.voxels.size
            self.rows = {layer: [db.rows(layer, [k]).copy() for k in range(n)] for layer in ("layer23", "layer45")}


@pytest.fixture(scope="module")
def pristine(robot, tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzzdb")
    p = build_database(robot, 90, 150, d / "pristine.h5", progress=False, threads=1)
    return Pristine(p, robot)


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzzwork")


def _reads_correctly(path, ref: Pristine) -> bool:
    """True: opened and every value equals the pristine file's. False: a one-line
    DatabaseError. Anything else fails the test."""
    try:
        db = open_db(path, ref.robot)
    except DatabaseError as e:
        assert "\n" not in str(e) and str(path) in str(e)
        return False
    try:
        assert db.grid.step_deg == ref.step
        assert all(np.array_equal(a, b) for a, b in zip(db.grid.values_deg, ref.grid))
        assert np.array_equal(db.voxels.origin, ref.vox[0]) and db.voxels.edge == ref.vox[1]
        assert db.voxels.shape == ref.vox[2]
        assert np.array_equal(db.scqd, ref.scqd)
        for layer, rows in ref.rows.items():
            for k, want in enumerate(rows):
                assert np.array_equal(db.rows(layer, [k]), want), (layer, k)
    except DatabaseError as e:
        assert "\n" not in str(e)
        return False
    finally:
        db.close()
    return True


def _check_damaged(path, ref: Pristine):
    before = hashlib.sha256(path.read_bytes()).hexdigest()
    ok = _reads_correctly(path, ref)
    r = CliRunner().invoke(main, ["info", str(path)])
    _clean(r)
    if r.exit_code == 0:
        assert ok and "checksums   ok" in r.output
    else:
        assert r.exit_code == 2, r.output
        _one_error_line(r.stderr)
    assert hashlib.sha256(path.read_bytes()).hexdigest() == before      # reading wrote nothing
    return ok


def _write(work, name, data: bytes):
    p = work / name
    p.write_bytes(data)
    return p


@FUZZ
@given(frac=st.floats(0, 1, exclude_max=True))
def test_truncated_files(pristine, work, frac):
    p = _write(work, "trunc.h5", pristine.raw[: int(frac * len(pristine.raw))])
    assert not _check_damaged(p, pristine)        # HDF5 knows its end of file: never a read


@settings(FUZZ, max_examples=60)
@given(flips=st.lists(st.tuples(st.floats(0, 1, exclude_max=True), st.integers(1, 255)), min_size=1, max_size=8))
def test_flipped_bytes(pristine, work, flips):
    raw = bytearray(pristine.raw)
    for frac, x in flips:
        raw[int(frac * len(raw))] ^= x
    p = _write(work, "flip.h5", bytes(raw))
    _check_damaged(p, pristine)


def _edited(pristine, work, edit):
    p = work / "edit.h5"
    shutil.copy(pristine.path, p)
    with h5py.File(p, "r+") as f:
        edit(f)
    return p


def _with_attr(pristine, work, obj, name, value):
    """A copy of the pristine file with attribute ``name`` of ``obj`` ("" = the root) set."""
    def edit(f):
        (f[obj] if obj else f).attrs[name] = value
    return _edited(pristine, work, edit)


_TEXT = st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\0"), max_size=20)


@settings(FUZZ, max_examples=15)
@given(fmt=st.one_of(_TEXT, st.sampled_from(["armdb.db/0", "armdb.db/1", "armdb.db/3", "armdb.db/2 ", "ARMDB.DB/2"])))
def test_wrong_format_version(pristine, work, fmt):
    assume(fmt != FORMAT)
    p = _with_attr(pristine, work, "", "format", fmt)
    assert not _check_damaged(p, pristine)
    # armdb.db/1 is readable, but its voxel ids are x-major: a Morton file relabelled is refused
    with pytest.raises(DatabaseError, match="is not supported|not an armdb database|does not match grid/voxels"):
        open_db(p, pristine.robot)


@settings(FUZZ, max_examples=15)
@given(sha=st.one_of(st.text("0123456789abcdef", min_size=64, max_size=64), _TEXT))
def test_another_robots_hash(pristine, work, sha):
    assume(sha != pristine.robot.sha256)
    p = _with_attr(pristine, work, "", "urdf_sha256", sha)
    assert not _check_damaged(p, pristine)
    with pytest.raises(DatabaseError, match="another robot"):
        open_db(p, pristine.robot)


_NAMES = ["scqd", "layer23", "layer45", "layer23/ids", "layer23/indptr", "layer45/ids", "layer45/indptr",
          "grid", "grid/q1", "grid/q3", "grid/q5", "grid/voxels"]
_ATTRS = [("", "format"), ("", "urdf_sha256"), ("", "step_deg"), ("grid/voxels", "origin"),
          ("grid/voxels", "edge"), ("grid/voxels", "shape")]


@settings(FUZZ, max_examples=25)
@given(names=st.lists(st.sampled_from(_NAMES), min_size=1, max_size=3, unique=True),
       attrs=st.lists(st.sampled_from(_ATTRS), max_size=2, unique=True))
def test_missing_datasets_and_attributes(pristine, work, names, attrs):
    def edit(f):
        for n in names:
            if n in f:
                del f[n]
        for obj, a in attrs:
            if obj in f or obj == "":
                o = f[obj] if obj else f
                if a in o.attrs:
                    del o.attrs[a]
    p = _edited(pristine, work, edit)
    assert not _check_damaged(p, pristine)


@settings(FUZZ, max_examples=20)
@given(which=st.sampled_from(_ATTRS[2:] + [("scqd", "count")]),
       value=st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10 ** 6, 10 ** 6),
                       st.lists(st.floats(-10, 10), min_size=3, max_size=3), _TEXT))
def test_wrong_grid_attributes(pristine, work, which, value):
    """A plausible-looking but wrong grid attribute is an error, never a wrong grid."""
    obj, a = which
    p = _with_attr(pristine, work, obj, a, value)
    _check_damaged(p, pristine)


@settings(FUZZ, max_examples=12)
@given(flips=st.lists(st.tuples(st.floats(0, 1, exclude_max=True), st.integers(1, 255)), min_size=1, max_size=4),
       cut=st.one_of(st.none(), st.floats(0, 1, exclude_max=True)))
def test_build_over_a_damaged_file(pristine, work, flips, cut):
    """`armdb build --out damaged.h5`: refused (file untouched) or a complete new database."""
    raw = bytearray(pristine.raw)
    for frac, x in flips:
        raw[int(frac * len(raw))] ^= x
    if cut is not None:
        raw = raw[: int(cut * len(raw))]
    p = _write(work, "target.h5", bytes(raw))
    r = CliRunner().invoke(main, ["build", "--step", "90", "--voxel", "150", "--out", str(p), "--quiet", "--threads", "1"])
    _clean(r)
    if r.exit_code == 2:
        assert "--force" in _one_error_line(r.stderr)
        assert p.read_bytes() == bytes(raw)
    else:
        assert r.exit_code == 0, r.output
        assert content_hash(p) == pristine.hash
    assert sorted(x.name for x in work.iterdir() if x.name.startswith(".")) == []


def test_damaged_string_heap_does_not_hang(pristine, work):
    """libhdf5 loops forever on a global heap whose free-space size shrank onto zeros; the
    user-block guard (store.check_heaps) turns it into an error. Checked in a child process
    with a timeout so that a regression fails instead of hanging the suite."""
    raw = bytearray(pristine.raw)
    o = raw.find(b"GCOL", 4096)
    assert o > 0
    size = int.from_bytes(raw[o + 8:o + 16], "little")
    p, end = o + 16, o + size
    while p + 16 <= end:                      # find the free-space object (index 0)
        idx = int.from_bytes(raw[p:p + 2], "little")
        osize = int.from_bytes(raw[p + 8:p + 16], "little")
        if idx == 0:
            raw[p + 8:p + 16] = (osize - 64).to_bytes(8, "little")
            break
        p += 16 + ((osize + 7) & ~7)
    else:
        pytest.skip("no free space in the first string heap")
    path = _write(work, "heap.h5", bytes(raw))
    code = ("import sys\nfrom armdb.db import open_db\nfrom armdb.errors import DatabaseError\n"
            "try:\n    open_db(sys.argv[1]).close()\nexcept DatabaseError as e:\n    print(e)\n")
    r = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert "string heap" in r.stdout
    # armdb info reads the stored URDF (a string in such a heap) before opening: guarded too
    r = subprocess.run([sys.executable, "-m", "armdb", "info", str(path)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "string heap" in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr


# ---------------------------------------------------------------------------------------
# malformed and adversarial scenes (armdb.scene.load_scene, armdb query)
# ---------------------------------------------------------------------------------------

def _scene_api():
    scene = pytest.importorskip("armdb.scene")
    if not hasattr(scene, "load_scene"):
        pytest.skip("armdb.scene.load_scene is not written yet")
    return scene


def _query_available():
    if "query" not in main.commands:
        pytest.skip("armdb query is not written yet")


_ANY_NUMBER = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10 ** 30, 10 ** 30),
                        st.sampled_from([0, -1, 1e308, -1e308, 5e-324]))
_JUNK = st.one_of(st.none(), st.booleans(), _TEXT, st.lists(st.integers(), max_size=3), st.dictionaries(_TEXT, st.integers(), max_size=2))
_VALUE = st.one_of(_ANY_NUMBER, _JUNK)
_VEC = st.one_of(st.lists(_ANY_NUMBER, min_size=0, max_size=4), _VALUE)
_REASONABLE = st.floats(-0.7, 0.7)


@st.composite
def _obstacle(draw, wild=True):
    t = draw(st.sampled_from(["sphere", "box", "cylinder"]) if not wild else
             st.one_of(st.sampled_from(["sphere", "box", "cylinder"]), st.sampled_from(["cone", "", "SPHERE"]), _JUNK))
    d = {"type": t}
    if not wild:                     # well formed: exactly the keys of its type
        size = st.floats(0.005, 0.12)
        d["center"] = draw(st.lists(_REASONABLE, min_size=3, max_size=3))
        keys = {"sphere": ("radius",), "box": ("size",), "cylinder": ("radius", "height")}[t]
        for k in keys:
            d[k] = draw(st.one_of(size, st.lists(size, min_size=3, max_size=3)) if k == "size" else size)
        return d
    if draw(st.booleans()):
        d["center"] = draw(_VEC)
    for k in ("radius", "size", "height"):
        if draw(st.booleans()):
            d[k] = draw(st.one_of(_VALUE, _VEC) if k == "size" else _VALUE)
    if wild and draw(st.integers(0, 9)) == 0:
        d[draw(_TEXT)] = draw(_VALUE)
    return d


@st.composite
def _endpoint(draw, wild=True):
    k = draw(st.sampled_from(["position", "joints_deg", "both", "none"]) if wild else
             st.sampled_from(["position", "joints_deg"]))
    d = {}
    if k in ("position", "both"):
        d["position"] = draw(_VEC if wild else st.lists(_REASONABLE, min_size=3, max_size=3))
    if k in ("joints_deg", "both"):
        d["joints_deg"] = draw(st.lists(_ANY_NUMBER if wild else st.floats(-150, 150), min_size=0 if wild else 5,
                                        max_size=7 if wild else 5))
    return d


@st.composite
def _scene(draw, wild=True):
    d = {}
    if draw(st.booleans()):
        d["name"] = draw(st.one_of(_TEXT, _JUNK) if wild else _TEXT)
    if draw(st.integers(0, 4)) or not wild:
        d["obstacles"] = draw(st.one_of(st.lists(_obstacle(wild), max_size=5), _JUNK) if wild else
                              st.lists(_obstacle(wild), max_size=5))
    for k in ("start", "goal"):
        if draw(st.integers(0, 5)) or not wild:
            d[k] = draw(st.one_of(_endpoint(wild), _JUNK) if wild else _endpoint(wild))
    if wild and draw(st.integers(0, 3)) == 0:
        d["options"] = draw(st.one_of(st.dictionaries(st.sampled_from(["e1", "e2", "max_rounds", "bogus"]), _VALUE,
                                                      max_size=2), _JUNK))
    return d


def _dump(path, data):
    path.write_text(yaml.safe_dump(data, allow_unicode=True))
    return path


@settings(FUZZ, max_examples=50)
@given(data=st.one_of(_scene(wild=True), _JUNK))
def test_load_scene_malformed(work, data):
    scene = _scene_api()
    p = _dump(work / "s.yaml", data)
    try:
        s = scene.load_scene(p)
    except ArmdbError as e:
        assert "\n" not in str(e)
        return
    for ob in s.obstacles:                        # accepted: everything finite and positive
        assert np.all(np.isfinite(ob.center))
        assert all(math.isfinite(x) and x >= 0 for x in (ob.radius, ob.height, *np.ravel(ob.size)))


@settings(FUZZ, max_examples=30)
@given(text=st.text(max_size=200))
def test_load_scene_garbage_text(work, text):
    scene = _scene_api()
    p = work / "g.yaml"
    p.write_bytes(text.encode("utf-8", "surrogatepass"))        # lone surrogates: not valid UTF-8
    try:
        scene.load_scene(p)
    except ArmdbError as e:
        assert "\n" not in str(e)


def _query(scene_path, db_path, *extra, trajectory=False):
    """Run `armdb query` on a scene file: (0, result) after checking the returned path, or
    (2, the one error line). A returned path must be free by the pinocchio + coal oracle at
    0.25 deg and keep the margin from the obstacles."""
    out = scene_path.with_suffix(".path.json")
    out.unlink(missing_ok=True)
    args = ["query", str(scene_path), "--db", str(db_path), "--path-out", str(out), *extra] + \
        ([] if trajectory else ["--no-trajectory"])
    r = CliRunner().invoke(main, args)
    _clean(r)
    if currently_in_test_context():
        event(f"exit {r.exit_code}")
    if r.exit_code == 0:
        assert "path points" in r.output, r.output
        _check_returned_path(scene_path, out)
        return 0, r
    assert r.exit_code == 2, r.output
    assert not out.exists()
    return 2, _one_error_line(r.stderr)


def _check_returned_path(scene_path, path_file):
    import json

    from armdb.model.robot import load_robot
    from armdb.scene import load_scene
    from oracle import PinOracle
    d = json.loads(path_file.read_text())
    scene = load_scene(scene_path)
    q = np.radians(np.array(d["waypoints_deg"]))
    hit, clear = PinOracle(load_robot().urdf_path, scene.obstacles).polyline(q, 0.25)
    assert not hit.any(), f"the returned path collides: {scene_path.read_text()}"
    assert clear.min() >= d["options"]["margin"] - 1e-9


@settings(FUZZ, max_examples=25)
@given(data=_scene(wild=True))
def test_query_malformed_scenes(work, db20_path, data):
    _scene_api()
    _query_available()
    _query(_dump(work / "q.yaml", data), db20_path)


_PAPER_START, _PAPER_GOAL = [0.460, 0.088, 0.076], [0.200, 0.400, 0.100]


@settings(FUZZ, max_examples=25)
@given(obstacles=st.lists(_obstacle(wild=False), max_size=6),
       far=st.lists(st.tuples(st.sampled_from(["sphere", "box"]), st.floats(1, 1e6), st.floats(1e-3, 10)), max_size=3),
       start=st.one_of(*[st.just({"position": _PAPER_START})] * 3, _endpoint(wild=False)),
       goal=st.one_of(*[st.just({"position": _PAPER_GOAL})] * 3, _endpoint(wild=False)))
def test_query_adversarial_scenes(work, db20_path, obstacles, far, start, goal):
    """Well-formed scenes the planner may or may not solve: obstacles anywhere (also far
    outside the workspace), random endpoints. A path or one error line, never a traceback."""
    _scene_api()
    _query_available()
    obs = list(obstacles)
    for kind, dist, s in far:
        obs.append({"type": kind, "center": [dist, -dist, dist / 2], **({"radius": s} if kind == "sphere" else {"size": s})})
    _query(_dump(work / "a.yaml", {"obstacles": obs, "start": start, "goal": goal}), db20_path)


@settings(FUZZ, max_examples=3)
@given(n=st.integers(500, 3000), seed=st.integers(0, 2 ** 16))
def test_query_huge_number_of_obstacles(work, db20_path, n, seed):
    _scene_api()
    _query_available()
    rng = np.random.default_rng(seed)
    c = rng.uniform([-0.7, -0.7, 0.02], [0.7, 0.7, 0.7], (4 * n, 3))
    c = c[np.hypot(c[:, 0], c[:, 1]) > 0.15][:n]       # clear of the base: the planner has to work
    obs = [{"type": "sphere", "center": [float(x) for x in p], "radius": 0.005} for p in c]
    _query(_dump(work / "h.yaml", {"obstacles": obs, "start": {"position": _PAPER_START},
                                    "goal": {"position": _PAPER_GOAL}}), db20_path)


@pytest.mark.parametrize("case", ["covers_base", "start_is_goal", "start_in_obstacle", "goal_in_obstacle",
                                  "joints_out_of_limits", "nan_center"])
def test_query_impossible_tasks_are_one_line_errors(work, db20_path, case):
    _scene_api()
    _query_available()
    scene = {"obstacles": [{"type": "sphere", "center": [0.25, 0.15, 0.25], "radius": 0.05}],
             "start": {"position": _PAPER_START}, "goal": {"position": _PAPER_GOAL}}
    if case == "covers_base":
        scene["obstacles"].append({"type": "box", "center": [0, 0, 0.05], "size": [0.3, 0.3, 0.1]})
    elif case == "start_is_goal":
        scene["goal"] = {"position": _PAPER_START}
    elif case == "start_in_obstacle":
        scene["obstacles"].append({"type": "sphere", "center": _PAPER_START, "radius": 0.04})
    elif case == "goal_in_obstacle":
        scene["obstacles"].append({"type": "box", "center": _PAPER_GOAL, "size": 0.05})
    elif case == "joints_out_of_limits":
        scene["start"] = {"joints_deg": [0, 0, 0, 0, 1000]}
    elif case == "nan_center":
        scene["obstacles"][0]["center"] = [float("nan"), 0.1, 0.2]
    # start = goal is a one-point path; with a trajectory there is no motion to plan
    code, line = _query(_dump(work / f"{case}.yaml", scene), db20_path, trajectory=case == "start_is_goal")
    assert code == 2, f"{case}: expected an error, got a path"
