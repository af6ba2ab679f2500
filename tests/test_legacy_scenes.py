"""Scene files of the format before posed obstacles load unchanged: every example scene and
the random sphere/box/cylinder scenes of tests/data/legacy_scenes.json give the voxels, the
CSpace and the exact-check answers the code of that time gave (digests it recorded)."""

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
LEGACY = json.loads((HERE / "data" / "legacy_scenes.json").read_text())


def _entries():
    return [pytest.param(e, id=e.get("file") or e["scene"]["name"]) for e in LEGACY["scenes"]]


@pytest.mark.parametrize("entry", _entries())
def test_legacy_scene_unchanged(entry, robot, db20):
    import sys
    sys.path.insert(0, str(HERE / "data"))
    from legacy_scenes import scene_digests
    if "file" in entry:
        data, source = yaml.safe_load((ROOT / entry["file"]).read_text()), str(ROOT / entry["file"])
    else:
        data, source = entry["scene"], entry["scene"]["name"]
    configs = np.random.default_rng(LEGACY["configs_seed"]).uniform(robot.lower, robot.upper,
                                                                  (LEGACY["n_configs"], robot.dof))
    assert scene_digests(robot, db20, data, source, configs) == entry["digests"]
