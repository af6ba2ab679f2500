"""Benchmark scene families (after MotionBenchMaker's): table-top pick, under-table pick,
box, small / tall / thin bookshelf, cage; laid out for any arm, scaled to its reach.

``layout(family, scale, rng)`` returns the obstacles (scene-file mappings: axis-aligned
boxes and upright cylinders) and two regions (axis-aligned boxes, metres) the start and
the goal TCP positions are drawn from. The furniture faces the arm from one of the four
horizontal axis directions (boxes stay axis-aligned), at distances, heights and sizes in
units of the arm's reach ``scale.reach`` (the largest TCP distance from the shoulder) and
above its shoulder height where the family says so. Solving the start and goal by IK and
checking them is armdb.experiments.scenegen's job; this module only knows geometry.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import SceneError

FAMILIES = ("table_pick", "table_under_pick", "box", "bookshelf_small", "bookshelf_tall", "bookshelf_thin", "cage")
ALIASES = {"shelf": "bookshelf_small", "table": "table_pick", "under_table": "table_under_pick"}
DIRECTIONS = ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))


@dataclass(frozen=True)
class Scale:
    reach: float                     # m: largest TCP distance from the shoulder
    shoulder: np.ndarray             # (3,) m: the shoulder (joint 2's origin at q = 0)


@dataclass(frozen=True)
class Layout:
    obstacles: list                  # scene-file obstacle mappings
    start_region: tuple              # (lo (3,), hi (3,)) m
    goal_region: tuple


def family_name(name: str) -> str:
    """The family called ``name`` (or an alias); SceneError naming the choices."""
    f = ALIASES.get(name, name)
    if f not in FAMILIES:
        raise SceneError(f"--family must be one of {', '.join(FAMILIES + tuple(ALIASES))} or all, got {name!r}")
    return f


class _Frame:
    """Local coordinates (a: away from the arm along ``d``, b: sideways, c: up) on an
    axis-aligned horizontal direction d; lengths in units of the reach."""

    def __init__(self, scale: Scale, d):
        self.R = scale.reach
        self.d = np.array([d[0], d[1], 0.0])
        self.e = np.array([-d[1], d[0], 0.0])
        self.o = np.array([scale.shoulder[0], scale.shoulder[1], 0.0])

    def point(self, a, b, c) -> np.ndarray:
        return self.o + self.R * (a * self.d + b * self.e) + np.array([0.0, 0.0, self.R * c])

    def box(self, a, b, c, sa, sb, sc) -> dict:
        """A box centred at local (a, b, c) with local edges (sa, sb, sc)."""
        size = self.R * (sa * np.abs(self.d) + sb * np.abs(self.e) + sc * np.array([0.0, 0.0, 1.0]))
        return {"type": "box", "center": _r(self.point(a, b, c)), "size": _r(size)}

    def cylinder(self, a, b, c, r, h) -> dict:
        return {"type": "cylinder", "center": _r(self.point(a, b, c)), "radius": _r(self.R * r),
                "height": _r(self.R * h)}

    def region(self, lo, hi) -> tuple:
        """The world box spanned by local corners lo and hi (each (a, b, c))."""
        p, q = self.point(*lo), self.point(*hi)
        return np.minimum(p, q), np.maximum(p, q)


def _r(x):
    return round(float(x), 4) if np.ndim(x) == 0 else [round(float(v), 4) for v in x]


def _table(f: _Frame, a0, depth, width, top, thick=0.03, leg=0.04) -> list:
    """A table top (near edge at a0, top surface at height ``top``) on four legs."""
    out = [f.box(a0 + depth / 2, 0.0, top - thick / 2, depth, width, thick)]
    for sa in (leg / 2, depth - leg / 2):
        for sb in (-1, 1):
            out.append(f.box(a0 + sa, sb * (width / 2 - leg / 2), (top - thick) / 2, leg, leg, top - thick))
    return out


def _table_pick(f: _Frame, rng, h) -> Layout:
    a0, depth, width = rng.uniform(0.35, 0.45), rng.uniform(0.35, 0.45), rng.uniform(0.8, 1.0)
    top = rng.uniform(0.05, 0.3)
    obs = _table(f, a0, depth, width, top)
    for _ in range(int(rng.integers(2, 5))):                  # objects standing on the table
        a, b = a0 + rng.uniform(0.08, depth - 0.08), rng.uniform(-width / 2 + 0.08, width / 2 - 0.08)
        hh = rng.uniform(0.06, 0.14)
        if rng.random() < 0.5:
            obs.append(f.cylinder(a, b, top + hh / 2, rng.uniform(0.02, 0.04), hh))
        else:
            obs.append(f.box(a, b, top + hh / 2, rng.uniform(0.03, 0.07), rng.uniform(0.03, 0.07), hh))
    goal = f.region((a0 + 0.05, -width / 2 + 0.05, top + 0.04), (a0 + depth - 0.1, width / 2 - 0.05, top + 0.2))
    start = f.region((0.15, -0.7, h + 0.05), (0.35, -0.45, h + 0.35))
    return Layout(obs, start, goal)


def _table_under_pick(f: _Frame, rng, h) -> Layout:
    a0, depth, width = rng.uniform(0.3, 0.4), rng.uniform(0.4, 0.5), rng.uniform(0.8, 1.0)
    top = rng.uniform(0.35, 0.5)
    obs = _table(f, a0, depth, width, top)
    goal = f.region((a0 + 0.05, -width / 2 + 0.1, 0.06), (a0 + 0.2, width / 2 - 0.1, top - 0.12))
    start = f.region((a0 + 0.05, -width / 2 + 0.1, top + 0.06), (a0 + depth - 0.15, width / 2 - 0.1, top + 0.3))
    return Layout(obs, start, goal)


def _box(f: _Frame, rng, h) -> Layout:
    a0, inner, wall = rng.uniform(0.35, 0.45), rng.uniform(0.3, 0.4), rng.uniform(0.15, 0.25)
    t = 0.02
    ac = a0 + inner / 2
    obs = [f.box(ac, 0.0, t / 2, inner + 2 * t, inner + 2 * t, t),
           f.box(a0 - t / 2, 0.0, wall / 2, t, inner + 2 * t, wall),
           f.box(a0 + inner + t / 2, 0.0, wall / 2, t, inner + 2 * t, wall),
           f.box(ac, -inner / 2 - t / 2, wall / 2, inner, t, wall),
           f.box(ac, inner / 2 + t / 2, wall / 2, inner, t, wall)]
    goal = f.region((a0 + 0.06, -inner / 2 + 0.06, t + 0.04), (a0 + inner - 0.06, inner / 2 - 0.06, wall))
    start = f.region((0.2, -0.75, h + 0.05), (0.45, -0.5, h + 0.3))
    return Layout(obs, start, goal)


def _shelf(f: _Frame, rng, a0, depth, width, levels, bottom, gap, t) -> tuple[list, list]:
    """Side walls, back, top and boards of a bookshelf whose open front is at a0; the
    cells as (lo, hi) local boxes of free space."""
    height = levels * gap + t
    ac, zc = a0 + depth / 2, bottom + height / 2
    obs = [f.box(ac, -width / 2 - t / 2, zc, depth, t, height), f.box(ac, width / 2 + t / 2, zc, depth, t, height),
           f.box(a0 + depth + t / 2, 0.0, zc, t, width + 2 * t, height)]
    cells = []
    for k in range(levels + 1):
        z = bottom + k * gap + t / 2
        obs.append(f.box(ac, 0.0, z, depth, width, t))
        if k < levels:
            cells.append(((a0 + 0.3 * depth, -width / 2 + 0.06, z + t / 2 + 0.04),
                          (a0 + 0.6 * depth, width / 2 - 0.06, z + gap - t / 2 - 0.04)))
    if bottom > t:                                             # a plinth under the lowest board
        obs.append(f.box(ac, 0.0, bottom / 2, depth, width, bottom))
    return obs, cells


def _bookshelf(f: _Frame, rng, h, kind: str) -> Layout:
    if kind == "small":
        depth, width, levels, gap, t = rng.uniform(0.25, 0.3), rng.uniform(0.6, 0.8), 2, rng.uniform(0.28, 0.34), 0.02
    elif kind == "tall":
        depth, width, levels, gap, t = rng.uniform(0.25, 0.3), rng.uniform(0.45, 0.6), 4, rng.uniform(0.25, 0.3), 0.02
    else:                                                      # thin: shallow, thin boards, wide
        depth, width, levels, gap, t = rng.uniform(0.16, 0.2), rng.uniform(0.8, 1.0), 3, rng.uniform(0.24, 0.28), 0.01
    bottom = rng.uniform(0.0, 0.12)
    a0 = rng.uniform(0.35, 0.45)
    obs, cells = _shelf(f, rng, a0, depth, width, levels, bottom, gap, t)
    k = rng.permutation(len(cells))
    return Layout(obs, f.region(*cells[k[0]]), f.region(*cells[k[1]]))


def _cage(f: _Frame, rng, h) -> Layout:
    a0, side, height = rng.uniform(0.35, 0.45), rng.uniform(0.35, 0.45), rng.uniform(0.35, 0.5)
    r, bar = 0.015, 0.025
    ac = a0 + side / 2
    obs = []
    for sa in (0, side):
        for sb in (-side / 2, side / 2):
            obs.append(f.cylinder(a0 + sa, sb, height / 2, r, height))
    for z in (bar / 2, height - bar / 2, rng.uniform(0.35, 0.65) * height):   # bottom, top and a middle ring
        obs += [f.box(a0, 0.0, z, bar, side, bar), f.box(a0 + side, 0.0, z, bar, side, bar),
                f.box(ac, -side / 2, z, side, bar, bar), f.box(ac, side / 2, z, side, bar, bar)]
    obs.append(f.box(ac, 0.0, height + bar / 2, side + bar, side + bar, bar))    # the lid
    goal = f.region((a0 + 0.08, -side / 2 + 0.08, 0.06), (a0 + side - 0.08, side / 2 - 0.08, height - 0.08))
    start = f.region((0.2, -0.75, h + 0.05), (0.45, -0.5, h + 0.3))
    return Layout(obs, start, goal)


_MAKERS = {"table_pick": _table_pick, "table_under_pick": _table_under_pick, "box": _box,
           "bookshelf_small": lambda f, rng, h: _bookshelf(f, rng, h, "small"),
           "bookshelf_tall": lambda f, rng, h: _bookshelf(f, rng, h, "tall"),
           "bookshelf_thin": lambda f, rng, h: _bookshelf(f, rng, h, "thin"), "cage": _cage}


def layout(family: str, scale: Scale, rng: np.random.Generator) -> Layout:
    """One random layout of ``family`` for an arm of ``scale``, facing a random axis direction."""
    d = DIRECTIONS[int(rng.integers(len(DIRECTIONS)))]
    f = _Frame(scale, d)
    return _MAKERS[family_name(family)](f, rng, float(scale.shoulder[2]) / scale.reach)
