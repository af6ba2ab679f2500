"""Comparing database files dataset by dataset (tests of distributed / resumed builds)."""

import h5py
import numpy as np

from armdb.db.store import VOLATILE_ATTRS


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
