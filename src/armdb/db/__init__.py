"""The collision database: HDF5 store, build orchestration, reading and extraction."""

from .build import build_database, default_db_path, ensure_db  # noqa: F401
from .database import Database, open_db  # noqa: F401
