"""Layers point one way: a module imports armdb modules of its own rank or lower only, and
armdb-internal imports sit at module top except in the commands (lazy loading keeps
``armdb --help`` fast) and the few imports in DEFERRED. An AST walk over src/armdb;
docs/architecture.md lists the ranks. And every Python function is shorter than
MAX_FUNCTION_LINES."""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parent.parent / "src" / "armdb"

# module or package -> rank; the longest matching name wins
RANKS = {
    "armdb._core": 0, "armdb._version": 0, "armdb.errors": 0, "armdb.progress": 0, "armdb.grid": 0,
    "armdb.settings": 0, "armdb.clock": 0, "armdb.cachedir": 0, "armdb.files": 0,
    "armdb.model": 1,
    "armdb.scene": 2,
    "armdb.cspace": 3,
    "armdb.db": 4,
    "armdb.plan": 5,
    "armdb.traj": 6,
    "armdb.viz": 7,
    "armdb.viz.meshcat": 8,          # shows a trajectory file with verify.sim's robot and obstacles
    "armdb.verify": 8,
    "armdb.pipeline": 9,
    "armdb.experiments": 10,
    "armdb.commands": 11, "armdb.cli": 11, "armdb.__main__": 11, "armdb": 11,
}
# where armdb imports may sit inside functions: the commands, the CLI, the package's API
LAZY_OK = ("armdb.commands", "armdb.cli", "armdb")
# (importer, imported) pairs deferred elsewhere: what a path-only query from a cached
# database does not need, the trajectory code (armdb.traj, with scipy) and the build
DEFERRED = (
    ("armdb.pipeline.run", "armdb.traj"),             # before the clock starts, with the trajectory only
    ("armdb.pipeline.trajectory", "armdb.traj"),
    ("armdb.pipeline.outputs", "armdb.traj.trajfile"),
    ("armdb.pipeline.outputs", "armdb.viz.plots"),
    ("armdb.db", "armdb.db.build"),                   # build_database, by the package's __getattr__
    ("armdb.db.cache", "armdb.db.build"),             # ensure_db, when the file is missing or stale
)


def _rank(name: str, ranks: dict) -> int | None:
    best = None
    for key, r in ranks.items():
        if (name == key or name.startswith(key + ".")) and (best is None or len(key) > len(best)):
            best = key
    return None if best is None else ranks[best]


def _modules(root: Path, package: str) -> dict[str, Path]:
    out = {}
    for p in sorted(root.rglob("*.py")):
        parts = p.relative_to(root).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join((package,) + parts)] = p
    return out


def _targets(node, importer: str, is_pkg: bool, package: str, known) -> list[str]:
    """The package-internal modules an import statement names."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names if a.name == package or a.name.startswith(package + ".")]
    if node.level:
        base = importer.split(".") if is_pkg else importer.split(".")[:-1]
        base = base[:len(base) - (node.level - 1)]
        base = ".".join(base + ([node.module] if node.module else []))
    else:
        base = node.module or ""
    if not (base == package or base.startswith(package + ".")):
        return []
    return [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names]


def _imports(tree):
    """(node, inside a function) for every import statement."""
    stack = [(tree, False)]
    while stack:
        node, in_fn = stack.pop()
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.Import, ast.ImportFrom)):
                yield child, in_fn
            stack.append((child, in_fn or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))))


def layer_violations(root: Path, package: str, ranks: dict, lazy_ok=(), deferred=()) -> list[str]:
    """One line per upward import, import of a missing or unranked module, module without a
    rank, or package-internal import inside a function outside ``lazy_ok`` (names of
    modules or packages, matched like ranks) that is not one of the (importer, imported)
    pairs ``deferred``."""
    mods = _modules(root, package)
    known = set(mods) | set(ranks)
    out = []
    for name, path in mods.items():
        where = f"{path.relative_to(root.parent)}"
        r_from = _rank(name, ranks)
        if r_from is None:
            out.append(f"{where}: {name} has no rank")
            continue
        lazy = any(name == k or (name.startswith(k + ".") and k != package) for k in lazy_ok)
        tree = ast.parse(path.read_text(), str(path))
        for node, in_fn in _imports(tree):
            for target in _targets(node, name, path.name == "__init__.py", package, known):
                r_to = _rank(target, ranks)
                if target not in known:
                    out.append(f"{where}:{node.lineno}: {name} imports {target}, which does not exist")
                elif r_to is None:
                    out.append(f"{where}:{node.lineno}: {name} imports {target}, which has no rank")
                elif r_to > r_from:
                    out.append(f"{where}:{node.lineno}: {name} (rank {r_from}) imports {target} (rank {r_to})")
                if in_fn and not lazy and (name, target) not in deferred:
                    out.append(f"{where}:{node.lineno}: {name} imports {target} inside a function")
    return out


def test_armdb_imports_point_down_and_sit_at_module_top():
    bad = layer_violations(SRC, "armdb", RANKS, LAZY_OK, DEFERRED)
    assert not bad, "\n".join(bad)


def _write(root: Path, files: dict) -> None:
    for rel, text in files.items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)


def test_checker_reports_upward_and_in_function_imports(tmp_path):
    root = tmp_path / "pkg"
    _write(root, {
        "__init__.py": "",
        "base.py": "X = 1\n",
        "low/__init__.py": "from ..base import X\n",                  # down: fine
        "low/a.py": "import os\n\nfrom . import b\nfrom ..high import Y\n",   # line 4: up
        "low/b.py": "def f():\n    import pkg.base\n    return pkg.base.X\n",  # in a function
        "high.py": "from .low import a\nY = 2\n",
        "cmd.py": "def run():\n    from .high import Y\n    return Y\n",       # lazy allowed here
        "stray.py": "",
    })
    ranks = {"pkg.base": 0, "pkg.low": 1, "pkg.high": 2, "pkg.cmd": 3, "pkg": 3}
    bad = layer_violations(root, "pkg", ranks, lazy_ok=("pkg.cmd",))
    assert bad == ["pkg/low/a.py:4: pkg.low.a (rank 1) imports pkg.high (rank 2)",
                   "pkg/low/b.py:2: pkg.low.b imports pkg.base inside a function"], bad
    # a deferred pair is allowed inside a function, and only that pair
    _write(root, {"low/b.py": "def f():\n    import pkg.base\n    from . import c\n", "low/c.py": ""})
    bad = layer_violations(root, "pkg", ranks, lazy_ok=("pkg.cmd",), deferred=(("pkg.low.b", "pkg.base"),))
    assert bad == ["pkg/low/a.py:4: pkg.low.a (rank 1) imports pkg.high (rank 2)",
                   "pkg/low/b.py:3: pkg.low.b imports pkg.low.c inside a function"], bad
    (root / "low/c.py").unlink()
    # a module without a rank, and an upward import spelled absolutely
    del ranks["pkg"]
    _write(root, {"low/b.py": "import pkg.cmd\nfrom .c import Z\n"})
    bad = layer_violations(root, "pkg", ranks, lazy_ok=("pkg.cmd",))
    assert "pkg/low/b.py:1: pkg.low.b (rank 1) imports pkg.cmd (rank 3)" in bad
    assert "pkg/low/b.py:2: pkg.low.b imports pkg.low.c, which does not exist" in bad
    assert "pkg/__init__.py: pkg has no rank" in bad and "pkg/stray.py: pkg.stray has no rank" in bad


# -- function length --------------------------------------------------------------------------

MAX_FUNCTION_LINES = 60


def long_functions(root: Path, package: str, limit: int = MAX_FUNCTION_LINES) -> list[tuple[str, int, str, int]]:
    """(file, line, name, lines) of every function or method of at least ``limit`` lines,
    counted from its first decorator (click options included) to its last line, longest
    first."""
    out = []
    for name, path in _modules(root, package).items():
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - min([node.lineno] + [d.lineno for d in node.decorator_list]) + 1
                if n >= limit:
                    out.append((str(path.relative_to(root.parent)), node.lineno, node.name, n))
    return sorted(out, key=lambda x: -x[3])


def test_every_function_is_shorter_than_the_limit():
    found = long_functions(SRC, "armdb")
    bad = [f"{f}:{line}: {name} has {n} lines" for f, line, name, n in found]
    assert not bad, f"functions of {MAX_FUNCTION_LINES} lines or more:\n" + "\n".join(bad)


def test_long_function_checker_counts_decorators_and_methods(tmp_path):
    root = tmp_path / "pkg"
    body = "".join(f"    x{i} = {i}\n" for i in range(56))
    _write(root, {
        "__init__.py": "",
        "a.py": "def short():\n" + body + "    return 1\n",                       # 58 lines
        "b.py": "@dec\n@dec\ndef decorated():\n" + body + "    return 1\n",       # 60 with its decorators
        "c.py": "class K:\n    def m(self):\n" + body.replace("    ", "        ") +
                "        y = 1\n        return y\n",                                  # a 59-line method
    })
    assert long_functions(root, "pkg") == [("pkg/b.py", 3, "decorated", 60)]
    assert long_functions(root, "pkg", limit=59) == [("pkg/b.py", 3, "decorated", 60), ("pkg/c.py", 2, "m", 59)]
