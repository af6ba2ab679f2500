"""The built-arm cache (model/armcache.py): a model loaded before loads without its URDF
parsed (no yourdfpy, no trimesh), equal to the parsed one; a changed or moved mesh file,
a damaged entry or a foreign pickle make it parse again."""

import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import trimesh

from armdb.model.armcache import arm_key
from armdb.model.robot import load_robot
from armdb.model.urdf import ModelChoices

ARM5 = Path(__file__).resolve().parents[1] / "src/armdb/robots/arm5.urdf"
CHOICES = ModelChoices(acm_samples=0)


def _arm(d: Path, uri: str) -> Path:
    p = d / "arm.urdf"
    p.write_text(ARM5.read_text().replace(
        '<link name="link3">',
        f'<link name="link3"><collision><geometry><mesh filename="{uri}"/></geometry></collision>', 1))
    return p


def _mesh(robot):
    return [g.mesh for g in robot.geoms if g.kind == 3][0]


def _entries(cache: Path):
    return sorted((cache / "model").glob("*.pkl"))


def _same_model(a, b):
    assert a.sha256 == b.sha256 and a.joint_names == b.joint_names and a.tool_link == b.tool_link
    np.testing.assert_array_equal(a.joint_origins, b.joint_origins)
    np.testing.assert_array_equal(a.lower, b.lower)
    assert [(g.body, g.kind, g.link) for g in a.geoms] == [(g.body, g.kind, g.link) for g in b.geoms]
    for ga, gb in zip(a.geoms, b.geoms):
        np.testing.assert_array_equal(ga.pose, gb.pose)
        if ga.kind == 3:
            np.testing.assert_array_equal(ga.mesh.vertices, gb.mesh.vertices)
            np.testing.assert_array_equal(ga.mesh.faces, gb.mesh.faces)


def test_a_cached_arm_loads_without_the_urdf_parser(tmp_path, monkeypatch):
    (tmp_path / "meshes").mkdir()
    trimesh.creation.box([0.04, 0.06, 0.08]).export(tmp_path / "meshes/box.stl")
    p = _arm(tmp_path, "meshes/box.stl")
    cache = tmp_path / "cache"
    monkeypatch.setenv("ARMDB_CACHE", str(cache))
    parsed = load_robot(p, CHOICES)
    assert len(_entries(cache)) == 1
    code = ("import sys; from armdb.model.robot import load_robot; from armdb.model.urdf import ModelChoices; "
            f"r = load_robot({str(p)!r}, ModelChoices(acm_samples=0)); "
            "print(r.sha256, 'yourdfpy' in sys.modules, 'trimesh' in sys.modules); "
            "r.chain; print('scipy.spatial' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env=dict(os.environ, ARMDB_CACHE=str(cache))).stdout.split()
    assert out == [parsed.sha256, "False", "False", "False"]    # the meshes' hulls come with the entry
    spec = ("import sys; from armdb.commands.model_options import RobotSpec; "
            f"r = RobotSpec(urdf={str(p)!r}, acm_samples=0).load(); print(r.sha256, 'yourdfpy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", spec], capture_output=True, text=True, check=True,
                         env=dict(os.environ, ARMDB_CACHE=str(cache))).stdout.split()
    assert out == [parsed.sha256, "False"]        # the command line's robot options: no --hold, no parse
    _same_model(load_robot(p, CHOICES), parsed)          # in this process, from the entry
    monkeypatch.setenv("ARMDB_CACHE", str(tmp_path / "empty"))
    _same_model(load_robot(p, CHOICES), parsed)          # parsed again with no cache


def test_a_changed_or_moved_mesh_is_read_again(tmp_path, monkeypatch):
    monkeypatch.setenv("ARMDB_CACHE", str(tmp_path / "cache"))
    for d in ("a/mypkg", "b/mypkg"):
        (tmp_path / d).mkdir(parents=True)
        trimesh.creation.box([0.04, 0.06, 0.08]).export(tmp_path / d / "box.stl")
    p = _arm(tmp_path, "package://mypkg/box.stl")
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "a"))
    first = _mesh(load_robot(p, CHOICES))
    assert first.source == str(tmp_path / "a/mypkg/box.stl")
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "b"))        # the same bytes elsewhere
    assert _mesh(load_robot(p, CHOICES)).source == str(tmp_path / "b/mypkg/box.stl")
    trimesh.creation.box([0.05, 0.06, 0.08]).export(tmp_path / "b/mypkg/box.stl")   # other bytes, same file
    lo, hi = _mesh(load_robot(p, CHOICES)).bounds
    np.testing.assert_allclose(hi - lo, [0.05, 0.06, 0.08], atol=1e-9)


class Touch:        # unpickled, it touches a file: a pickle naming objects other than an arm's
    def __init__(self, path):
        self.path = path

    def __reduce__(self):
        return (Path.touch, (Path(self.path),))


def test_a_damaged_or_foreign_entry_is_computed_again(tmp_path, monkeypatch):
    cache = tmp_path / "cache"
    monkeypatch.setenv("ARMDB_CACHE", str(cache))
    want = load_robot(ARM5, CHOICES)
    (entry,) = _entries(cache)
    assert entry.stem == arm_key(ARM5.read_text(), ARM5, CHOICES, ())

    marker = tmp_path / "touched"
    live = pickle.dumps({"files": [], "arm": Touch(marker)})
    pickle.loads(live)
    assert marker.exists()                  # the pickle does run code when loaded as it is
    marker.unlink()
    for bad in (b"not a pickle", live):
        entry.write_bytes(bad)
        _same_model(load_robot(ARM5, CHOICES), want)
        assert pickle.loads(entry.read_bytes())["arm"].name == want.name    # written again
    assert not marker.exists()
    other = load_robot(ARM5, ModelChoices(acm_samples=0, tool="link5"))   # another choice: another entry
    assert other.tool_link == "link5" and len(_entries(cache)) == 2


def test_without_readable_sources_nothing_is_cached(tmp_path, monkeypatch):
    """Where the modules' source cannot be read (a bytecode-only install) the arm is
    parsed every time and no entry is written."""
    from armdb.model import armcache
    cache = tmp_path / "cache"
    monkeypatch.setenv("ARMDB_CACHE", str(cache))
    monkeypatch.setattr(armcache, "_SOURCES", ("no_such_module.py",))
    robot = load_robot(ARM5, CHOICES)
    assert robot.dof == 5 and _entries(cache) == []
