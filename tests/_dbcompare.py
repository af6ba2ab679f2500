"""Comparing database files dataset by dataset (tests of distributed / resumed builds), and
random obstacles around the arm to extract them with."""

import math

import h5py
import numpy as np

from armdb.db.store import VOLATILE_ATTRS
from armdb.scene import Obstacle


def _attrs(obj):
    out = {}
    for k, v in obj.attrs.items():
        if k in VOLATILE_ATTRS:
            continue
        out[k] = v.tolist() if hasattr(v, "tolist") else v
    return out


def assert_same_database(a, b):
    """Every group, dataset (dtype, shape, values) and attribute of a and b agree, except
    the attributes that record when and how long (created, build_seconds)."""
    with h5py.File(a, "r") as fa, h5py.File(b, "r") as fb:
        na, nb = [], []
        fa.visit(na.append)
        fb.visit(nb.append)
        assert sorted(na) == sorted(nb)
        assert _attrs(fa) == _attrs(fb)
        n_data = 0
        for name in na:
            x, y = fa[name], fb[name]
            assert type(x) is type(y), name
            assert _attrs(x) == _attrs(y), name
            if isinstance(x, h5py.Dataset):
                assert x.dtype == y.dtype and x.shape == y.shape, name
                assert np.array_equal(x[()], y[()]), name
                n_data += 1
        assert n_data >= 12      # robot/urdf, q1..q5, voxels, scqd, 2 x (indptr, ids)


def random_obstacles(rng):
    """2-4 obstacles around the arm at random azimuths: boxes (some long and thin, which
    the turns make into rotated boards), spheres, cylinders."""
    out = []
    for _ in range(int(rng.integers(2, 5))):
        r, a, z = rng.uniform(0.12, 0.7), rng.uniform(-math.pi, math.pi), rng.uniform(0.03, 0.8)
        c = np.array([r * math.cos(a), r * math.sin(a), z])
        k = rng.integers(4)
        if k == 0:
            out.append(Obstacle("box", c, size=rng.uniform(0.02, 0.15, 3)))
        elif k == 1:
            out.append(Obstacle("box", c, size=rng.permutation([rng.uniform(0.2, 0.4), 0.01, rng.uniform(0.05, 0.2)])))
        elif k == 2:
            out.append(Obstacle("sphere", c, radius=rng.uniform(0.01, 0.08)))
        else:
            out.append(Obstacle("cylinder", c, radius=rng.uniform(0.01, 0.06), height=rng.uniform(0.02, 0.2)))
    return out
