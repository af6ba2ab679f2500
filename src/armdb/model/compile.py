"""A RobotModel in the C++ core: its compiled chain (made once per model), the geometry its
database rasterizes, and its allowed-collision matrix (computed once, then cached).

Mesh occupancy (``ModelChoices.occupancy``): ``exact`` rasterizes every mesh with the mesh
kernel (surface by separating axes, interior by column crossings); ``cover`` rasterizes a
body's meshes as the boxes of a grid of a quarter voxel edge that they meet, merged
(cpp/mesh.h cover_boxes): a superset at most 0.43 voxel edges thicker, much faster on dense
meshes; ``auto`` covers the bodies whose meshes have more than AUTO_TRIANGLES triangles.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np

from .. import _core
from ..cachedir import cache_dir, write_cached
from ..errors import RobotError
from .acm import ACM, adjacent_pairs, compute_acm, srdf_pairs
from .shapes import BOX, MESH, build_cores

AUTO_TRIANGLES = 4000
COVER_FRACTION = 0.25       # cover cell edge / voxel edge
OCCUPANCY = ("auto", "exact", "cover")


def _geom_tuple(body, code, pose, size, mesh):
    return (int(body), int(code), np.ascontiguousarray(pose, dtype=np.float64),
            np.ascontiguousarray(size, dtype=np.float64), mesh)


def geom_tuples(robot) -> list:
    build_cores([g.mesh for g in robot.geoms if g.mesh is not None])
    return [_geom_tuple(g.body, g.kind, g.pose, g.size, g.mesh.core if g.mesh is not None else None)
            for g in robot.geoms]


def mimic_tuples(robot) -> list:
    return [(m.parent, np.ascontiguousarray(m.origin), np.ascontiguousarray(m.axis), bool(m.prismatic), int(m.leader),
             float(m.multiplier), float(m.offset), m.reach(robot.lower, robot.upper)) for m in robot.mimic]


def self_pairs(robot, acm: ACM | None) -> np.ndarray:
    """(P, 2) geometry pairs checked for self-collision: on different bodies, and (with an
    ACM) of links whose contact it does not allow; without one, bodies that are not
    parent and child."""
    out = []
    G = robot.geoms
    n = robot.dof

    def parent(b):
        return -1 if b == 0 else (b - 1 if b <= n else robot.mimic[b - n - 1].parent)
    for i in range(len(G)):
        for j in range(i + 1, len(G)):
            a, b = G[i].body, G[j].body
            if a == b:
                continue
            if acm is None:
                if parent(a) != b and parent(b) != a:
                    out.append((i, j))
            elif not acm.allows(G[i].link, G[j].link):
                out.append((i, j))
    return np.array(out, dtype=np.int64).reshape(-1, 2)


def compile_chain(robot, occ: list | None = None):
    """The C++ chain of the real geometry with the ACM's self pairs (occ: raster geometry)."""
    acm = robot.acm if robot.acm.samples or robot.acm.disabled else None
    return _core.Chain(np.ascontiguousarray(robot.joint_origins), np.ascontiguousarray(robot.joint_axes),
                       np.ascontiguousarray(robot.tool), geom_tuples(robot), occ or [], mimic_tuples(robot),
                       self_pairs(robot, acm))


def occupancy_geometry(robot, voxel_edge: float) -> list:
    """The raster geometry for a database of this voxel edge ([] when it is the real one)."""
    mode = robot.choices.occupancy
    if not robot.has_meshes or mode == "exact":
        return []
    h = COVER_FRACTION * voxel_edge
    out = []
    for b in sorted({g.body for g in robot.geoms}):
        gs = [g for g in robot.geoms if g.body == b]
        meshes = [g for g in gs if g.kind == MESH]
        cover = bool(meshes) and (mode == "cover" or sum(len(g.mesh.faces) for g in meshes) > AUTO_TRIANGLES)
        for g in gs:
            if not (cover and g.kind == MESH):
                out.append(_geom_tuple(g.body, g.kind, g.pose, g.size, g.mesh.core if g.mesh is not None else None))
        if cover:
            poses, sizes = _core.cover_boxes([g.mesh.core for g in meshes], [np.ascontiguousarray(g.pose) for g in meshes], h)
            out += [_geom_tuple(b, BOX, P, s, None) for P, s in zip(poses, sizes)]
    return out


def build_chain(robot, voxel_edge: float):
    """The chain a database of this voxel edge is built with (made once per edge)."""
    cache = robot.__dict__.setdefault("_chain_build", {})
    c = cache.get(voxel_edge)
    if c is None:
        occ = occupancy_geometry(robot, voxel_edge)
        c = robot.chain if not occ else compile_chain(robot, occ)
        cache[voxel_edge] = c
    return c


# ---------------------------------------------------------------------------- the ACM

def link_pairs(robot) -> list[tuple[str, str]]:
    """Pairs (a < b) of links with geometry on different bodies."""
    body = {}
    for g in robot.geoms:
        body[g.link] = g.body
    names = sorted(body)
    return [(a, b) for i, a in enumerate(names) for b in names[i + 1:] if body[a] != body[b]]


def make_acm(robot, joints: list[tuple[str, str]], threads: int = 0) -> ACM:
    """Compute the ACM of a model (model/acm.py) with its compiled chain."""
    pairs = link_pairs(robot)
    with_geometry = {g.link for g in robot.geoms}
    srdf = srdf_pairs(robot.choices.srdf, _all_links(joints), "--srdf") if robot.choices.srdf else []
    chain = compile_chain(dataclasses.replace(robot, acm=ACM()))
    geo_pairs = [[(i, j) for i, gi in enumerate(robot.geoms) for j, gj in enumerate(robot.geoms)
                  if i < j and {gi.link, gj.link} == set(p)] for p in pairs]

    def contacts(q, todo):
        flat = [gp for t in todo for gp in geo_pairs[t]]
        if not flat:
            return np.zeros(len(todo), dtype=np.int64)
        hit = chain.pair_contacts(np.ascontiguousarray(q), np.array(flat, dtype=np.int64), threads)
        out, k = [], 0
        for t in todo:
            m = len(geo_pairs[t])
            out.append(int(hit[:, k:k + m].any(axis=1).sum()) if m else 0)
            k += m
        return np.array(out, dtype=np.int64)
    return compute_acm(pairs, contacts, robot.lower, robot.upper, adjacent_pairs(joints, with_geometry), srdf,
                       robot.choices.acm_samples)


def _all_links(joints) -> set[str]:
    return {x for j in joints for x in j}


def _unknown_links(acm: ACM, links: set[str]) -> list[str]:
    return sorted({x for a, b, _ in acm.disabled for x in (a, b)} - links)


def with_acm(robot, acm: ACM | None, joints: list[tuple[str, str]], threads: int = 0):
    """The robot with its ACM: the given one, the cached one, or a new one (then cached)."""
    links = _all_links(joints)
    if acm is None:
        path = cache_dir() / "acm" / f"{robot.sha256[:24]}.json"
        acm = _cached_acm(path, links)
        if acm is None:
            acm = make_acm(robot, joints, threads)
            write_cached(path, json.dumps(acm.as_json()).encode())
    elif unknown := _unknown_links(acm, links):
        raise RobotError(f"the stored ACM names link {unknown[0]!r}, which is not in the URDF")
    return dataclasses.replace(robot, acm=acm)


def _cached_acm(path, links) -> ACM | None:
    """The ACM cached at path, or None where there is none, it does not parse, or it names
    a link not in ``links`` (stale)."""
    try:
        acm = ACM.from_json(json.loads(path.read_text()))
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return None if _unknown_links(acm, links) else acm


def check_occupancy(mode: str) -> str:
    if mode not in OCCUPANCY:
        raise RobotError(f"--mesh-occupancy must be one of {', '.join(OCCUPANCY)}, got {mode!r}")
    return mode
