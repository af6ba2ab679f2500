"""The outputs stage: the files a query writes, each atomically and only after everything
was planned and checked. The trajectory's writers (armdb.traj) are imported only
when there is a trajectory to write: a path-only query does without them."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ArmdbError
from ..files import atomic_write, plain
from ..plan.validate import edge_samples
from ..viz.plots3d import write_scene_png

FIGURE_STEP_RAD = float(np.radians(1.0))      # scene.png of a path: its edges sampled this finely


@dataclass(frozen=True)
class Outputs:
    """What a query writes (None: nothing): the trajectory file (armdb.trajectory/1), its
    samples as CSV, the discrete path (armdb.path/1) and a directory of figures."""

    trajectory: str | Path | None = None
    csv: str | Path | None = None
    path: str | Path | None = None
    plots: str | Path | None = None

    def targets(self, trajectory_stage: bool) -> dict:
        """The files to write, checked before planning (ArmdbError naming the flag)."""
        if not trajectory_stage and (self.trajectory is not None or self.csv is not None):
            raise ArmdbError("a trajectory file or CSV needs the trajectory stage (it was turned off)")
        out = {k: _file(v, flag) for k, v, flag in (("trajectory", self.trajectory, "--out"),
                                                     ("csv", self.csv, "--csv"), ("path", self.path, "--path-out"))
               if v is not None}
        if self.plots is not None:
            p = Path(self.plots)
            if p.exists() and not p.is_dir():
                raise ArmdbError(f"{p}: exists and is not a directory (--plots needs a directory)")
            out["plots"] = p
        return out


def _file(path, flag: str) -> Path:
    p = Path(path)
    if p.is_dir():
        raise ArmdbError(f"{p}: is a directory; {flag} needs a file name")
    return p


def trajectory_data(tr, robot, scene, metrics) -> dict:
    """The trajectory file's content, validated."""
    from ..traj.trajfile import trajectory_dict, validate_trajectory
    d = trajectory_dict(tr, robot, scene=plain(scene.raw) if scene.raw else None, metrics=metrics)
    validate_trajectory(d, "trajectory")
    return d


def write_outputs(robot, scene, path, tr, data, targets: dict) -> dict:
    """Figures first and the trajectory file last: when anything fails there is no
    trajectory file (and every file that is written is complete)."""
    files: dict = {}
    if "plots" in targets:
        files["plots"] = write_figures(robot, scene, path, tr, targets["plots"])
    if "path" in targets:
        d = path.to_dict()
        d["urdf"] = str(robot.urdf_path)
        d["joint_names"] = list(robot.joint_names)
        files["path"] = atomic_write(targets["path"], json.dumps(d, indent=1) + "\n")
    if "csv" in targets:
        from ..traj.trajfile import write_csv
        files["csv"] = write_csv(targets["csv"], tr)
    if "trajectory" in targets:
        text = json.dumps(data, allow_nan=False, separators=(",", ":")) + "\n"
        files["trajectory"] = atomic_write(targets["trajectory"], text)
    return files


def write_figures(robot, scene, path, tr, directory) -> list[Path]:
    """The trajectory figures (armdb.viz.plots.write_plots; none without a trajectory) and
    scene.png: the arm at a few poses along the motion, the obstacles, the TCP path."""
    d = Path(directory)
    written = []
    try:
        d.mkdir(parents=True, exist_ok=True)
        if tr is not None:
            from ..viz.plots import write_plots
            written += write_plots(tr, d)
            q = tr.q
        else:
            w = path.waypoints_rad
            q = edge_samples(w[:-1], w[1:], FIGURE_STEP_RAD)[0] if len(w) > 1 else w
        title = scene.name or (Path(scene.source).stem if scene.source else None)
        written.append(write_scene_png(robot, q, scene.obstacles, d / "scene.png", title=title))
    except OSError as e:
        raise ArmdbError(f"{d}: cannot write the figures ({e.strerror or e})") from None
    return written
