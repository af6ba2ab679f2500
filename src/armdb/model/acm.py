"""The allowed-collision matrix: link pairs whose contact is not a self-collision.

Built the way MoveIt's setup assistant builds its default one (computeDefaultCollisions):
pairs of links with collision geometry; disabled are

* ``adjacent``: links joined by a joint, or by a chain of joints through links without
  geometry;
* ``default``: in contact at the default configuration (each chain joint at 0, or at the
  middle of its limits when 0 is outside them);
* ``always``: in contact in more than 95 % of 200 random configurations, in rounds until a
  round disables nothing more;
* ``never``: in contact in none of ``samples`` random configurations (MoveIt's default
  sampling density is 10,000);
* ``srdf``: an SRDF's ``<disable_collisions>``.

Links on one body (merged by fixed or held joints) never move apart and are not paired.
Random configurations are uniform within the joint limits, from a fixed seed, so the
matrix is a function of the model. Contact is the exact FCL test of the C++ core.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from ..errors import RobotError

REASONS = ("adjacent", "default", "always", "never", "srdf")
ALWAYS_TRIALS, ALWAYS_FRACTION = 200, 0.95


@dataclass(frozen=True)
class ACM:
    """disabled: ((link a, link b, reason), ...), a < b; samples: the 'never' rule's count."""

    disabled: tuple[tuple[str, str, str], ...] = ()
    samples: int = 0

    def allows(self, a: str, b: str) -> bool:
        return (min(a, b), max(a, b)) in self._pairs

    @property
    def _pairs(self):
        p = self.__dict__.get("_p")
        if p is None:
            p = {(a, b) for a, b, _ in self.disabled}
            object.__setattr__(self, "_p", p)
        return p

    def counts(self) -> dict[str, int]:
        out = {r: 0 for r in REASONS}
        for _, _, r in self.disabled:
            out[r] += 1
        return out

    def as_json(self) -> dict:
        return {"samples": self.samples, "disabled": [list(x) for x in self.disabled]}

    @classmethod
    def from_json(cls, d: dict) -> "ACM":
        """The ACM ``as_json`` wrote; ValueError names the first entry that is not one."""
        if not isinstance(d, dict):
            raise ValueError("the ACM is not a mapping")
        out = []
        for x in d.get("disabled", ()):
            if (not isinstance(x, (list, tuple)) or len(x) != 3 or not all(isinstance(s, str) for s in x)
                    or x[2] not in REASONS or not x[0] < x[1]):
                raise ValueError(f"ACM entry {x!r} is not (link a < link b, reason in {'/'.join(REASONS)})")
            out.append(tuple(x))
        samples = d.get("samples", 0)
        if not isinstance(samples, int) or samples < 0:
            raise ValueError(f"ACM sample count {samples!r} is not a count")
        return cls(tuple(out), samples)


def srdf_pairs(text: str, links: set[str], where: str) -> list[tuple[str, str]]:
    """The <disable_collisions link1= link2=> pairs of an SRDF; names must be links."""
    try:
        root = ET.fromstring(text)
    except ET.ParseError as e:
        raise RobotError(f"{where}: not valid XML ({e})") from None
    out = []
    for el in root.iter("disable_collisions"):
        a, b = el.get("link1"), el.get("link2")
        for x in (a, b):
            if x not in links:
                raise RobotError(f"{where}: <disable_collisions> names link {x!r}, which is not in the URDF")
        out.append((min(a, b), max(a, b)))
    return out


def adjacent_pairs(joints: list[tuple[str, str]], with_geometry: set[str]) -> set[tuple[str, str]]:
    """Link pairs joined by a joint, or through links without geometry (MoveIt's
    connection graph with geometry-less links contracted)."""
    nbr: dict[str, set[str]] = {}
    for p, c in joints:
        nbr.setdefault(p, set()).add(c)
        nbr.setdefault(c, set()).add(p)
    out = set()
    for a in with_geometry:
        seen, stack = {a}, [a]
        while stack:
            x = stack.pop()
            for y in nbr.get(x, ()):
                if y in seen:
                    continue
                seen.add(y)
                if y in with_geometry:
                    out.add((min(a, y), max(a, y)))
                else:
                    stack.append(y)
    return out


def default_configuration(lower, upper) -> np.ndarray:
    lo, hi = np.asarray(lower), np.asarray(upper)
    return np.where((lo <= 0) & (hi >= 0), 0.0, 0.5 * (lo + hi))


def compute_acm(pair_links: list[tuple[str, str]], contacts, lower, upper, adjacent: set, srdf: list,
                samples: int, seed: int = 0) -> ACM:
    """The ACM over ``pair_links`` (link pairs on different bodies, a < b).

    contacts(q (N, n), pairs: list of indices into pair_links) -> (len(pairs),) counts of
    the configurations in which each pair is in contact."""
    lo, hi = np.asarray(lower, dtype=np.float64), np.asarray(upper, dtype=np.float64)
    rng = np.random.default_rng(seed)
    reason: dict[tuple[str, str], str] = {}
    for p in pair_links:
        if p in adjacent:
            reason[p] = "adjacent"

    def open_pairs():
        return [i for i, p in enumerate(pair_links) if p not in reason]

    todo = open_pairs()
    if todo:
        hit = contacts(default_configuration(lo, hi)[None, :], todo)
        for i, c in zip(todo, hit):
            if c:
                reason[pair_links[i]] = "default"
    while True:
        todo = open_pairs()
        if not todo:
            break
        q = rng.uniform(lo, hi, size=(ALWAYS_TRIALS, len(lo)))
        hit = contacts(q, todo)
        found = [i for i, c in zip(todo, hit) if c > ALWAYS_TRIALS * ALWAYS_FRACTION]
        for i in found:
            reason[pair_links[i]] = "always"
        if not found:
            break
    todo = open_pairs()
    if todo and samples > 0:
        seen = np.zeros(len(todo), dtype=np.int64)
        for start in range(0, samples, 2000):
            q = rng.uniform(lo, hi, size=(min(2000, samples - start), len(lo)))
            seen += contacts(q, todo)
        for i, c in zip(todo, seen):
            if c == 0:
                reason[pair_links[i]] = "never"
    known = set(pair_links)
    for p in srdf:
        if p in known:
            reason.setdefault(p, "srdf")
    return ACM(tuple(sorted((a, b, r) for (a, b), r in reason.items())), int(samples))


def acm_summary(acm: ACM, n_pairs: int) -> str:
    c = acm.counts()
    checked = n_pairs - len(acm.disabled)
    parts = ", ".join(f"{c[r]} {r}" for r in REASONS if c[r])
    return (f"{len(acm.disabled)} of {n_pairs} link pairs disabled ({parts or 'none'}; 'never' over "
            f"{acm.samples:,} random configurations), {max(checked, 0)} checked")
