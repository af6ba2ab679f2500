"""The collision database: HDF5 store, build orchestration, reading and extraction."""

from .cache import default_db_path, ensure_db  # noqa: F401
from .database import Database, open_db  # noqa: F401


def __getattr__(name):
    # build_database on first use: opening a cached database needs none of the build machinery
    if name == "build_database":
        from .build import build_database
        return build_database
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
