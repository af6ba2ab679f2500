"""Bad robot input on the command line (issue #13 part 9): one line naming the problem,
exit code 2, nothing written; and armdb info shows the model a database was built for."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner

from armdb.cli import main

from test_urdf_model import ARM5, MIMIC, PUBLISHED, _mesh_arm, erd


def _run(args):
    return CliRunner().invoke(main, args)


def _bad(tmp_path, name):
    """A URDF file for each kind of bad input."""
    p = tmp_path / f"{name}.urdf"
    if name == "missing-mesh":
        p.write_text(_mesh_arm("meshes/none.stl"))
    elif name == "unknown-package":
        p.write_text(_mesh_arm("package://no_such_pkg/x.stl"))
    elif name == "no-triangles":
        (tmp_path / "empty.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
        p.write_text(_mesh_arm("empty.obj"))
    else:
        p.write_text(MIMIC)
    return p


@pytest.mark.parametrize("name, extra, msg", [
    ("missing-mesh", [], r"mesh file .*none.stl \(meshes/none.stl\) does not exist"),
    ("unknown-package", [], r"unknown package 'no_such_pkg'"),
    ("no-triangles", [], r"empty.obj has no triangles"),
    ("tree", ["--tool", "nowhere"], r"--tool 'nowhere': no such link in the tree"),
    ("tree", ["--hold", "j2=10"], r"--hold j2: joint 'j2' is on the planned chain"),
    ("tree", ["--hold", "nope=10"], r"--hold nope: no joint named 'nope'"),
    ("tree", ["--hold", "s=abc"], r"--hold s=abc: 'abc' is not a number"),
    ("tree", ["--range", "j2=10"], r"--range j2=10: expected NAME=LO:HI in degrees"),
])
def test_bad_robot_input_is_one_line_exit_2_nothing_written(tmp_path, name, extra, msg):
    out = tmp_path / "db.h5"
    r = _run(["build", "--urdf", str(_bad(tmp_path, name)), "--step", "60", "--voxel", "60", "--out", str(out),
              "--quiet", *extra])
    assert r.exit_code == 2, r.output
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ")
    import re
    assert re.search(msg, lines[0]), lines[0]
    assert not out.exists() and not list(tmp_path.glob(".db.h5*"))


def test_prismatic_chain_joint_on_the_command_line(tmp_path):
    out = tmp_path / "db.h5"
    r = _run(["build", "--urdf", str(erd() / PUBLISHED["panda"][0]), "--tool", "panda_leftfinger", "--out", str(out)])
    assert r.exit_code == 2 and "is prismatic" in r.output and len(r.output.strip().splitlines()) == 1
    assert not out.exists()


def test_info_shows_the_model(tmp_path):
    p = tmp_path / "tree.urdf"
    p.write_text(MIMIC)
    out = tmp_path / "db.h5"
    r = _run(["build", "--urdf", str(p), "--step", "60", "--voxel", "40", "--out", str(out), "--quiet",
              "--hold", "s=40", "--range", "j2=-90:120", "--acm-samples", "300"])
    assert r.exit_code == 0, r.output
    r = _run(["info", str(out), "--no-verify"])
    assert r.exit_code == 0, r.output
    text = r.output
    assert "chain       3 joints, root -> tool link 'tool', 1 mimic bodies" in text
    assert f"held        s={np.radians(40):g}" in text
    assert "ranges      j2=-90:120 deg" in text
    assert "'never' over 300 random configurations" in text
    # the same model is the database's: another --hold is another model, refused
    r = _run(["info", str(out), "--no-verify", "--urdf", str(p), "--hold", "s=50", "--range", "j2=-90:120",
              "--acm-samples", "300"])
    assert r.exit_code == 2 and "built for another robot" in r.output


@pytest.mark.parametrize("edit, loads", [
    (("adjacent", "adj`cent"), False),     # the fuzz case that was a KeyError traceback
    (("acm_samples", "acm_samplez"), True),  # still a description, but another model's
])
def test_a_damaged_model_description_is_one_line_exit_2(tmp_path, edit, loads):
    import h5py
    p = tmp_path / "tree.urdf"
    p.write_text(MIMIC)
    out = tmp_path / "db.h5"
    assert _run(["build", "--urdf", str(p), "--step", "60", "--voxel", "40", "--out", str(out), "--quiet",
                 "--acm-samples", "300"]).exit_code == 0
    with h5py.File(out, "r+") as f:
        model = str(f.attrs["model"])
        assert edit[0] in model
        f.attrs["model"] = model.replace(edit[0], edit[1], 1)
    r = _run(["info", str(out), "--no-verify"])
    assert r.exit_code == 2 and "does not match its checksum" in r.output, r.output
    assert len(r.output.strip().splitlines()) == 1
    # without the hash (files written before it was stored) the description itself is checked
    with h5py.File(out, "r+") as f:
        del f.attrs["model_sha256"]
    r = _run(["info", str(out), "--no-verify"])
    if loads:      # the default acm_samples: another model key
        assert r.exit_code == 2 and "built for another robot" in r.output, r.output
    else:
        assert r.exit_code == 2 and "cannot load the robot it was built for" in r.output, r.output
        assert len(r.output.strip().splitlines()) == 1


def test_acm_from_json_refuses_what_it_did_not_write():
    from armdb.model.acm import ACM
    good = ACM((("a", "b", "adjacent"), ("b", "c", "never")), 300)
    assert ACM.from_json(good.as_json()) == good
    for bad in ({"disabled": [["a", "b", "adj`cent"]]}, {"disabled": [["b", "a", "never"]]},
                {"disabled": [["a", "b"]]}, {"disabled": [["a", 3, "never"]]}, {"samples": -1}, {"samples": "x"}, []):
        with pytest.raises(ValueError):
            ACM.from_json(bad)


def test_robot_options_are_on_every_command():
    for cmd in ("build", "info", "query", "compare", "verify", "show"):
        flat = " ".join(_run([cmd, "--help"]).output.split())
        for opt in ("--urdf", "--tool", "--hold", "--range", "--package-path", "--srdf", "--acm-samples",
                    "--mesh-occupancy"):
            assert opt in flat, (cmd, opt)
    assert ARM5.is_file()


def test_a_stale_or_unreadable_cached_acm_is_computed_again(tmp_path, monkeypatch):
    """The ACM cached for a model is used only when it parses and names only the model's
    links; otherwise it is computed again (the same, it is seeded) and the cache rewritten."""
    import json
    from armdb.model.acm import ACM
    from armdb.model.robot import load_robot
    from armdb.model.urdf import ModelChoices
    monkeypatch.setenv("ARMDB_CACHE", str(tmp_path / "cache"))
    p = tmp_path / "tree.urdf"
    p.write_text(MIMIC)
    choices = ModelChoices(acm_samples=300)
    first = load_robot(p, choices).acm
    (f,) = (tmp_path / "cache" / "acm").glob("*.json")
    assert ACM.from_json(json.loads(f.read_text())) == first and first.disabled
    stale = ACM(first.disabled + (("nope", "tool", "never"),), first.samples)
    for text in (json.dumps(stale.as_json()), "not json", '{"disabled": [["a"]]}'):
        f.write_text(text)
        assert load_robot(p, choices).acm == first
        assert ACM.from_json(json.loads(f.read_text())) == first
