"""Writes legacy_scenes.json: scenes in the format before posed obstacles (examples/scenes
and random sphere/box/cylinder scenes) with digests of their voxels, CSpace and exact checks,
computed by the code of that time (commit 1725e3a). tests/test_legacy_scenes.py checks that today's
code gives the same.

usage (with that commit's armdb): python tests/data/legacy_scenes.py
"""
import hashlib
import json
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent


def random_scenes(n=12, seed=7):
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        obs = []
        for _ in range(int(rng.integers(1, 5))):
            c = [round(float(x), 4) for x in rng.uniform([-0.45, -0.45, 0.05], [0.45, 0.45, 0.5])]
            kind = ["sphere", "box", "box", "cylinder"][int(rng.integers(4))]
            if kind == "sphere":
                obs.append({"type": "sphere", "center": c, "radius": round(float(rng.uniform(0.02, 0.1)), 4)})
            elif kind == "box" and rng.uniform() < 0.5:
                obs.append({"type": "box", "center": c, "size": round(float(rng.uniform(0.03, 0.2)), 4)})
            elif kind == "box":
                obs.append({"type": "box", "center": c, "size": [round(float(x), 4) for x in rng.uniform(0.02, 0.2, 3)]})
            else:
                obs.append({"type": "cylinder", "center": c, "radius": round(float(rng.uniform(0.02, 0.1)), 4),
                            "height": round(float(rng.uniform(0.03, 0.3)), 4)})
        out.append({"name": f"legacy-{i}", "obstacles": obs, "start": {"joints_deg": [0, 0, 0, 0, 0]},
                    "goal": {"joints_deg": [30, 10, 10, 0, 0]}})
    return out


def digest(a) -> str:
    return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()


def scene_digests(robot, db, data, source, configs):
    from armdb.cspace.exact import Checker
    from armdb.grid import VoxelGrid
    from armdb.scene import grown, parse_scene
    sc = parse_scene(data, source)
    fine = VoxelGrid(np.array([-0.6, -0.6, 0.0]), 0.01, (120, 120, 70), "xyz")
    out = {}
    for m in (0.0, 0.01):
        obs = grown(sc.obstacles, m)
        vox = [o.shape.voxelize(db.voxels) for o in obs]
        out[f"margin{m:g}"] = {
            "voxels_db": [digest(v) for v in vox],
            "voxels_10mm": [digest(o.shape.voxelize(fine)) for o in obs],
            "cspace": digest(np.packbits(db.extract(obs).blocked)),
            "collides": digest(np.packbits(Checker(robot, obs).collides(configs))),
        }
    return out


def main():
    from armdb.db import ensure_db, open_db
    from armdb.model.robot import load_robot
    import yaml
    robot = load_robot()
    db = open_db(ensure_db(robot, 20, 20, progress=False), robot)
    rng = np.random.default_rng(3)
    configs = rng.uniform(robot.lower, robot.upper, (300, robot.dof))
    entries = []
    for p in sorted((ROOT / "examples" / "scenes").glob("*.yaml")):
        data = yaml.safe_load(p.read_text())
        entries.append({"file": f"examples/scenes/{p.name}", "digests": scene_digests(robot, db, data, str(p), configs)})
    for data in random_scenes():
        entries.append({"scene": data, "digests": scene_digests(robot, db, data, data["name"], configs)})
    out = {"commit": "1725e3a", "configs_seed": 3, "n_configs": 300, "scenes": entries}
    (HERE / "legacy_scenes.json").write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
