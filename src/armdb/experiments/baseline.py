"""Benchmarks' baselines: an earlier revision's src/ run beside today's code, in the same run."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

from .. import _core

ROOT = Path(__file__).resolve().parents[3]


def baseline_src(rev: str, tmp, core_file=None) -> Path:
    """src/ of git revision rev under tmp, with a C++ core beside its modules: core_file (an
    _core*.so built from rev), or this build's."""
    data = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "src"], check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(tmp)], input=data, check=True)
    dst = Path(tmp) / "src" / "armdb" / Path(_core.__file__).name
    dst.write_bytes(Path(core_file or _core.__file__).read_bytes())
    return Path(tmp) / "src"


def cli_code(src) -> str:
    """`python -c` code running armdb's command line from the src/ tree ``src`` (None: the install)."""
    return ("import sys; sys.meta_path[:] = [f for f in sys.meta_path if 'ScikitBuild' not in type(f).__name__]; "
            f"sys.path.insert(0, {str(src)!r}); " if src else "") + "from armdb.cli import main; main()"


def share_database(path, cache) -> bool:
    """Hard-link the database file into the baseline's cache, so that both read the same
    file through the same page cache: how a file came into the page cache (written, read
    ahead) changes what a cold extraction's page faults cost, by up to 1.7x here. A
    baseline that cannot read it gets its own. False where no link can be made."""
    cache.mkdir(parents=True, exist_ok=True)
    try:
        os.link(path, cache / Path(path).name)
    except OSError:
        return False
    return True
