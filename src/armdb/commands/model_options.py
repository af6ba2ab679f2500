"""The robot options every command shares (one click decorator): which URDF, its tool
link, held joints, ranges, package paths, SRDF, ACM samples and mesh occupancy."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path

import click

from ..errors import RobotError


@dataclass(frozen=True)
class RobotSpec:
    """The robot a command line names, as given (degrees for revolute joints)."""

    urdf: str | None = None
    tool: str | None = None
    hold: tuple[str, ...] = ()          # "NAME=VALUE"
    ranges: tuple[str, ...] = ()        # "NAME=LO:HI"
    package_path: tuple[str, ...] = ()
    srdf: str | None = None
    acm_samples: int = 10000
    occupancy: str = "auto"

    @property
    def is_default(self) -> bool:
        return self == RobotSpec()

    def choices(self, joint_types: dict):
        """ModelChoices in SI units; joint_types: name -> URDF joint type."""
        from ..model.urdf import ModelChoices
        hold = []
        for item in self.hold:
            name, value = _pair(item, "--hold", "NAME=VALUE")
            v = _number(value, f"--hold {item}")
            hold.append((name, v if joint_types.get(name) == "prismatic" else math.radians(v)))
        ranges = []
        for item in self.ranges:
            name, value = _pair(item, "--range", "NAME=LO:HI")
            lo, sep, hi = value.partition(":")
            if not sep:
                raise RobotError(f"--range {item}: expected NAME=LO:HI in degrees")
            ranges.append((name, math.radians(_number(lo, f"--range {item}")), math.radians(_number(hi, f"--range {item}"))))
        srdf = None
        if self.srdf is not None:
            try:
                srdf = Path(self.srdf).read_text()
            except OSError as e:
                raise RobotError(f"--srdf {self.srdf}: cannot read ({e.strerror})") from None
        if self.acm_samples < 0:
            raise RobotError(f"--acm-samples must be >= 0, got {self.acm_samples}")
        return ModelChoices(tool=self.tool, hold=tuple(hold), ranges=tuple(ranges), srdf=srdf,
                            acm_samples=self.acm_samples, occupancy=self.occupancy)

    def load(self, acm=None):
        """The RobotModel (the shipped arm when nothing is given)."""
        from ..model.robot import default_urdf, load_robot, urdf_joint_types
        path = Path(self.urdf) if self.urdf is not None else default_urdf()
        types = urdf_joint_types(path) if self.hold else {}      # --hold values are in the joint's units
        return load_robot(path, self.choices(types), self.package_path, acm=acm)


def _pair(item: str, opt: str, form: str) -> tuple[str, str]:
    name, sep, value = item.partition("=")
    if not sep or not name:
        raise RobotError(f"{opt} {item}: expected {form}")
    return name, value


def _number(text: str, what: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise RobotError(f"{what}: {text!r} is not a number") from None
    if not math.isfinite(v):
        raise RobotError(f"{what}: {text!r} is not a finite number")
    return v


_OPTIONS = [
    click.option("--urdf", type=click.Path(dir_okay=False), default=None,
                 help="Robot URDF as published: meshes, branched trees (default: the shipped 5-dof arm)."),
    click.option("--tool", default=None, metavar="LINK",
                 help="Tool link: the planned chain runs from the root to it, the TCP is its origin "
                      "(default: the link named 'tool')."),
    click.option("--hold", multiple=True, metavar="JOINT=VALUE",
                 help="Hold a joint off the chain at VALUE (deg; m for prismatic joints). Repeatable; "
                      "default 0 clamped into its limits."),
    click.option("--range", "ranges", multiple=True, metavar="JOINT=LO:HI",
                 help="Range of a chain joint in degrees (continuous joints: default -180:180). Repeatable."),
    click.option("--package-path", multiple=True, type=click.Path(file_okay=False), metavar="DIR",
                 help="Where package://NAME/ URIs look for NAME (before ROS_PACKAGE_PATH, installed packages "
                      "and the folders above the URDF). Repeatable."),
    click.option("--srdf", type=click.Path(dir_okay=False), default=None,
                 help="SRDF whose <disable_collisions> pairs the allowed-collision matrix adds."),
    click.option("--acm-samples", type=int, default=10000,
                 help="Random configurations of the ACM's 'never in contact' rule (as MoveIt's setup assistant)."),
    click.option("--mesh-occupancy", "occupancy", type=click.Choice(["auto", "exact", "cover"]), default="auto",
                 help="How a database rasterizes meshes: exact (separating axes), cover (boxes of a quarter voxel "
                      "that the mesh meets, a superset), auto (cover bodies of over 4000 triangles)."),
]
def robot_options(f):
    """Add the robot options to a click command; it receives them as one ``robot``
    (RobotSpec) argument."""
    @functools.wraps(f)
    def wrapper(*args, **kw):
        spec = RobotSpec(kw.pop("urdf"), kw.pop("tool"), tuple(kw.pop("hold")), tuple(kw.pop("ranges")),
                         tuple(kw.pop("package_path")), kw.pop("srdf"), kw.pop("acm_samples"), kw.pop("occupancy"))
        return f(*args, robot=spec, **kw)
    for opt in reversed(_OPTIONS):
        wrapper = opt(wrapper)
    return wrapper
