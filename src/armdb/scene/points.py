"""Point clouds for ``type: points`` obstacles: files (PLY through trimesh, PCD through
pypcd4, NPY with numpy), the point limit, and cropping to the arm's reach.

A file's point count is read from its header before its data: a cloud of more than
MAX_POINTS points is refused (memory stays bounded; downsample such clouds before, e.g.
with PCL's VoxelGrid filter). Every point must be finite unless the obstacle sets
``skip_nonfinite`` (organized clouds mark missing returns with NaN).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import SceneError, first_line

MAX_POINTS = 5_000_000
FORMATS = (".ply", ".pcd", ".npy")
_HEADER_BYTES = 1 << 16


def _header_lines(path: Path, end: bytes) -> list[str]:
    """The text lines of a file's header, up to and including the line starting with ``end``."""
    with open(path, "rb") as f:
        head = f.read(_HEADER_BYTES)
    lines = []
    for raw in head.split(b"\n"):
        line = raw.decode("ascii", errors="replace").strip()
        lines.append(line)
        if raw.startswith(end):
            return lines
    raise ValueError(f"no '{end.decode()}' line in the first {_HEADER_BYTES} bytes")


def _count(path: Path) -> int:
    """The number of points the file's header announces."""
    suffix = path.suffix.lower()
    if suffix == ".npy":
        a = np.load(path, mmap_mode="r", allow_pickle=False)
        if a.ndim != 2 or a.shape[1] != 3 or a.dtype.kind not in "fiu":
            raise ValueError(f"needs a numeric array of shape (N, 3), got {a.dtype} {a.shape}")
        return int(a.shape[0])
    if suffix == ".ply":
        lines = _header_lines(path, b"end_header")
        if not lines or lines[0] != "ply":
            raise ValueError("not a PLY file")
        for ln in lines:
            w = ln.split()
            if len(w) == 3 and w[0] == "element" and w[1] == "vertex":
                return int(w[2])
        raise ValueError("no vertex element")
    lines = _header_lines(path, b"DATA")
    for ln in lines:
        w = ln.split()
        if len(w) == 2 and w[0] == "POINTS":
            return int(w[1])
    raise ValueError("no POINTS line in the header")


def _read(path: Path) -> np.ndarray:
    suffix = path.suffix.lower()
    if suffix == ".npy":
        return np.asarray(np.load(path, allow_pickle=False), dtype=np.float64)
    if suffix == ".ply":
        import trimesh
        return np.asarray(trimesh.load(path, file_type="ply", process=False).vertices, dtype=np.float64).reshape(-1, 3)
    import pypcd4
    return np.asarray(pypcd4.PointCloud.from_path(path).numpy(("x", "y", "z")), dtype=np.float64)


def read_points(path, what: str) -> np.ndarray:
    """(N, 3) float64 points of a PLY, PCD or NPY file. SceneError naming ``what`` (the
    field, e.g. ``s.yaml: obstacles[2].file``) when the file cannot be read, holds no
    points or more than MAX_POINTS."""
    p = Path(path)
    if p.suffix.lower() not in FORMATS:
        raise SceneError(f"{what}: {p.name}: unknown point cloud format (read: {', '.join(FORMATS)})")
    try:
        n = _count(p)
    except OSError as e:
        raise SceneError(f"{what}: cannot read point cloud {p} ({e.strerror or first_line(e)})") from None
    except Exception as e:  # noqa: BLE001 - numpy's and our header parsing raise many kinds
        raise SceneError(f"{what}: cannot read point cloud {p} ({first_line(e)})") from None
    if n > MAX_POINTS:
        raise SceneError(f"{what}: {p.name} holds {n} points, more than armdb reads ({MAX_POINTS}); "
                         "downsample the cloud first")
    if n == 0:
        raise SceneError(f"{what}: {p.name} holds no points")
    try:
        pts = _read(p)
    except Exception as e:  # noqa: BLE001 - trimesh's and pypcd4's readers raise many kinds
        raise SceneError(f"{what}: cannot read point cloud {p} ({first_line(e)})") from None
    if pts.shape != (n, 3):
        raise SceneError(f"{what}: cannot read point cloud {p} (its header announces {n} points, "
                         f"its data hold {len(pts)})")
    return pts


def checked_points(pts: np.ndarray, what: str, skip_nonfinite: bool = False) -> np.ndarray:
    """The points, C-contiguous float64, with the non-finite ones dropped when asked;
    SceneError when one is not finite (else) or none is left."""
    pts = np.ascontiguousarray(pts, dtype=np.float64)
    ok = np.isfinite(pts).all(axis=1)
    if not ok.all():
        if not skip_nonfinite:
            i = int(np.flatnonzero(~ok)[0])
            raise SceneError(f"{what}: point {i} is not finite ({', '.join(f'{x:g}' for x in pts[i])}); "
                             "set skip_nonfinite: true to drop such points")
        pts = np.ascontiguousarray(pts[ok])
    if len(pts) == 0:
        raise SceneError(f"{what}: no points" + (" (every point is not finite)" if not ok.any() else ""))
    return pts


def reach_mask(world_points: np.ndarray, radius: float, robot) -> np.ndarray:
    """Points whose ball can meet the arm: within reach_radius + radius of joint 1's origin,
    and not below z = -radius (a body below the floor is a self-collision already)."""
    c = robot.joint_origins[0][:3, 3]
    R = robot.reach_radius() + radius
    d2 = np.einsum("ij,ij->i", world_points - c, world_points - c)
    return (d2 <= R * R) & (world_points[:, 2] >= -radius)
