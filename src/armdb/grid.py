"""Joint grid and voxel grid. The one place where degrees become radians.

Joint grid: joint i takes lo_i + k*step within its limits; a configuration's flat id is
C-order over (q1, ..., qn), q1 slowest. Voxel grid: cubic cells of edge ``edge`` from
``origin``; flat ids x-major or in Morton order (``VoxelGrid.order``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from . import _core
from .errors import GridError

MIN_STEP_DEG = 1.0
MIN_VOXEL_MM = 2.0


def deg(x):
    return np.degrees(x)


def rad(x):
    return np.radians(x)


@dataclass(frozen=True)
class JointGrid:
    values_deg: tuple[np.ndarray, ...]
    step_deg: float

    @classmethod
    def for_robot(cls, robot, step_deg: float) -> "JointGrid":
        if not (isinstance(step_deg, (int, float)) and math.isfinite(step_deg)) or step_deg <= 0:
            raise GridError(f"--step must be a positive number of degrees, got {step_deg}")
        if step_deg < MIN_STEP_DEG:
            raise GridError(f"--step {step_deg} deg is below the supported minimum of {MIN_STEP_DEG} deg")
        vals = []
        for i in range(robot.dof):
            lo = round(math.degrees(robot.lower[i]), 9)
            hi = round(math.degrees(robot.upper[i]), 9)
            n = int(math.floor((hi - lo) / step_deg + 1e-9)) + 1
            vals.append(np.round(lo + step_deg * np.arange(n), 9))
        return cls(tuple(vals), float(step_deg))

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(v) for v in self.values_deg)

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))

    @property
    def step_rad(self) -> float:
        return float(np.radians(self.step_deg))

    @cached_property
    def values_rad(self) -> tuple[np.ndarray, ...]:
        """Each joint's grid values in rad (computed once; read-only)."""
        out = tuple(np.radians(v) for v in self.values_deg)
        for v in out:
            v.flags.writeable = False
        return out

    @cached_property
    def zero_first_rad(self) -> tuple[np.ndarray, ...]:
        """Each joint's grid values in rad, nearest 0 first (stable: of two as near, the
        lower; computed once; read-only)."""
        out = tuple(v[np.argsort(np.abs(v), kind="stable")] for v in self.values_rad)
        for v in out:
            v.flags.writeable = False
        return out

    @cached_property
    def first_rad(self) -> np.ndarray:
        """(n,) each joint's lowest grid value in rad (read-only)."""
        out = np.array([v[0] for v in self.values_rad])
        out.flags.writeable = False
        return out

    @cached_property
    def core(self):
        """The grid in the C++ core (made once; not pickled)."""
        return _core.JointGrid(list(self.values_rad))

    def __getstate__(self):
        return {k: v for k, v in self.__dict__.items() if k not in ("core", "values_rad", "zero_first_rad", "first_rad")}

    def __setstate__(self, state):
        self.__dict__.update(state)

    def ids(self, index) -> np.ndarray:
        """Flat ids of integer grid indices (..., k) over the first k axes."""
        index = np.asarray(index)
        return np.ravel_multi_index(tuple(np.moveaxis(index, -1, 0)), self.shape[: index.shape[-1]])

    def index(self, ids, k: int | None = None) -> np.ndarray:
        """Integer grid indices (..., k) of flat ids over the first k axes."""
        k = len(self.shape) if k is None else k
        return np.stack(np.unravel_index(np.asarray(ids), self.shape[:k]), axis=-1)

    def config_rad(self, index) -> np.ndarray:
        """Joint angles (..., k) in rad of integer grid indices (..., k)."""
        index = np.asarray(index)
        v = self.values_rad
        return np.stack([v[i][index[..., i]] for i in range(index.shape[-1])], axis=-1)

    def nearest_index(self, q_rad) -> np.ndarray:
        q = np.degrees(np.asarray(q_rad, dtype=np.float64))
        out = []
        for i in range(q.shape[-1]):
            v = self.values_deg[i]
            k = np.rint((q[..., i] - v[0]) / self.step_deg).astype(np.int64)
            out.append(np.clip(k, 0, len(v) - 1))
        return np.stack(out, axis=-1)


VOXEL_ORDERS = ("xyz", "morton")


@dataclass(frozen=True)
class VoxelGrid:
    """Voxels of edge ``edge`` from ``origin``, shape (nx, ny, nz), and their ids.

    order "xyz": id = (i * ny + j) * nz + k. order "morton" (what builds use): the bits of
    i, j, k interleaved level by level, k's lowest (an axis of n voxels has ceil(log2 n)
    bits), so that a compact region's ids, and so its database rows, lie close together.
    Morton ids have gaps: ``size`` counts ids (database rows), ``n_voxels`` the voxels.
    The C++ core (geometry.h VoxelGrid) computes the same ids.
    """

    origin: np.ndarray   # (3,) m, the min corner of voxel (0, 0, 0)
    edge: float          # m
    shape: tuple[int, int, int]
    order: str = "xyz"

    def __post_init__(self):
        if self.order not in VOXEL_ORDERS:
            raise GridError(f"voxel order must be one of {', '.join(VOXEL_ORDERS)}, got {self.order!r}")

    @classmethod
    def for_robot(cls, robot, voxel_mm: float, order: str = "morton") -> "VoxelGrid":
        if not (isinstance(voxel_mm, (int, float)) and math.isfinite(voxel_mm)) or voxel_mm <= 0:
            raise GridError(f"--voxel must be a positive number of millimetres, got {voxel_mm}")
        if voxel_mm < MIN_VOXEL_MM:
            raise GridError(f"--voxel {voxel_mm} mm is below the supported minimum of {MIN_VOXEL_MM} mm")
        edge = voxel_mm / 1000.0
        R = robot.reach_radius()
        c = robot.joint_origins[0][:3, 3]
        lo = np.array([c[0] - R, c[1] - R, 0.0])
        hi = np.array([c[0] + R, c[1] + R, c[2] + R])
        lo = np.floor(lo / edge + 1e-9) * edge
        n = np.ceil((hi - lo) / edge - 1e-9).astype(int)
        return cls(lo, edge, (int(n[0]), int(n[1]), int(n[2])), order)

    @cached_property
    def _layout(self):
        """(spread, positions, n_ids): id = spread[0][i] + spread[1][j] + spread[2][k];
        Morton: bit b of axis a is bit positions[a][b] of the id."""
        n = [int(x) for x in self.shape]
        if self.order == "xyz":
            strides = (n[1] * n[2], n[2], 1)
            return [np.arange(n[a], dtype=np.int64) * strides[a] for a in range(3)], None, n[0] * n[1] * n[2]
        bits = [int(x - 1).bit_length() for x in n]
        pos, p = [[], [], []], 0
        for b in range(max(bits)):
            for a in (2, 1, 0):
                if b < bits[a]:
                    pos[a].append(p)
                    p += 1
        spread = []
        for a in range(3):
            x = np.arange(n[a], dtype=np.int64)
            spread.append(sum(((x >> b) & 1) << q for b, q in enumerate(pos[a])) if pos[a] else np.zeros_like(x))
        return spread, pos, 1 << p

    @property
    def morton(self) -> bool:
        return self.order == "morton"

    def __getstate__(self):
        return {k: v for k, v in self.__dict__.items() if k != "core"}

    def __setstate__(self, state):
        self.__dict__.update(state)

    @cached_property
    def core(self):
        """The grid in the C++ core (made once; not pickled)."""
        return _core.VoxelGrid(np.asarray(self.origin, dtype=np.float64), float(self.edge), tuple(int(x) for x in self.shape),
                               self.morton)

    @property
    def size(self) -> int:
        """Number of voxel ids (rows of a database layer); the voxels' ids are below it."""
        return self._layout[2]

    @property
    def n_voxels(self) -> int:
        return int(np.prod(self.shape))

    def ids(self, ijk) -> np.ndarray:
        ijk = np.asarray(ijk, dtype=np.int64)
        sp = self._layout[0]
        return sp[0][ijk[..., 0]] + sp[1][ijk[..., 1]] + sp[2][ijk[..., 2]]

    def index(self, ids) -> np.ndarray:
        """(..., 3) voxel indices of ids (of voxels: see ``is_voxel``)."""
        ids = np.asarray(ids, dtype=np.int64)
        if self.order == "xyz":
            return np.stack(np.unravel_index(ids, self.shape), axis=-1)
        pos = self._layout[1]
        return np.stack([sum(((ids >> q) & 1) << b for b, q in enumerate(pos[a])) if pos[a] else np.zeros_like(ids)
                         for a in range(3)], axis=-1)

    def is_voxel(self, ids) -> np.ndarray:
        ids = np.asarray(ids, dtype=np.int64)
        ok = (ids >= 0) & (ids < self.size)
        return ok & np.all(self.index(np.where(ok, ids, 0)) < np.array(self.shape), axis=-1)

    def all_ids(self) -> np.ndarray:
        """The ids of every voxel, ascending."""
        ids = np.arange(self.size, dtype=np.int64)
        return ids[self.is_voxel(ids)]

    def box(self, ids) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) corners (..., 3) of voxels."""
        lo = self.origin + self.index(ids) * self.edge
        return lo, lo + self.edge

    def centers(self, ids) -> np.ndarray:
        return self.origin + (self.index(ids) + 0.5) * self.edge
