"""Shared fixtures: the shipped robot, and databases built once per test session."""

import os
import signal

import numpy as np
import pytest

from armdb.model.robot import load_robot

# A suite started in the background of a non-interactive shell inherits SIGINT ignored, and
# so would every command it starts (an ignored signal stays ignored across exec): the tests
# that interrupt a build or `armdb show` with SIGINT need it delivered. A handler is reset
# to the default in a child at exec.
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture(scope="session")
def robot():
    return load_robot()


@pytest.fixture(scope="session", autouse=True)
def armdb_cache(tmp_path_factory):
    """Every test uses a private database cache (the default step-20 one is built at most once)."""
    d = tmp_path_factory.mktemp("armdb-cache")
    old = os.environ.get("ARMDB_CACHE")
    os.environ["ARMDB_CACHE"] = str(d)
    yield d
    if old is None:
        os.environ.pop("ARMDB_CACHE", None)
    else:
        os.environ["ARMDB_CACHE"] = old


@pytest.fixture(scope="session")
def db20_path(robot, armdb_cache):
    """The default database (step 20 deg, voxel 20 mm) in the session cache."""
    from armdb.db import ensure_db
    return ensure_db(robot, 20, 20, progress=False)


@pytest.fixture(scope="session")
def db20_deflate_path(robot, tmp_path_factory):
    """The default database stored deflate (compressed, checksummed chunks), for the tests
    of the chunk reader (the default storage maps the step-20 file's ids instead)."""
    from armdb.db import build_database
    return build_database(robot, 20, 20, tmp_path_factory.mktemp("db20-deflate") / "s20-v20.h5", progress=False,
                          storage="deflate")


@pytest.fixture(scope="session")
def db20(db20_path, robot):
    from armdb.db import open_db
    db = open_db(db20_path, robot)
    yield db
    db.close()


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
