"""The built arm of a URDF kept across processes, so that loading a model loaded before
does not parse its URDF again: yourdfpy and the trimesh it imports take about 0.6 s to
import, half of a fresh ``armdb query``'s wall time on the shipped arm.

An entry holds ``build_arm``'s result (its meshes' convex hulls and outer polytopes
included) and, for every collision mesh, its URI, scale, the file it resolved to and the
SHA-256 of that file's bytes. It is keyed by the URDF text, the resolved URDF path
(relative URIs resolve beside it), the choices, the package paths, the armdb version and
the source of the modules that build an arm (``_SOURCES``). It is
used only when every mesh URI resolves to the same file again (``PackageResolver``: the
environment's ROS_PACKAGE_PATH and installed packages included) with the same bytes;
else the URDF is parsed and the entry written again. The entries are pickles read back
by an unpickler that makes only the classes of model.urdf and model.shapes, and numpy arrays.
"""

from __future__ import annotations

import hashlib
import io
import pickle
from pathlib import Path

from .._version import __version__
from ..cachedir import cache_dir, write_cached
from ..errors import RobotError
from .urdf import Arm, ModelChoices, PackageResolver, build_arm, load_meshes, mesh_refs, parse_urdf

FORMAT = 1
_SOURCES = ("urdf.py", "shapes.py")      # this package's modules whose code shapes an Arm
_MODULES = ("armdb.model.urdf", "armdb.model.shapes")     # their classes
_NUMPY = ("dtype", "ndarray", "scalar", "_frombuffer", "_reconstruct")   # what rebuilds arrays


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def arm_key(text: str, path: Path, choices: ModelChoices, package_paths: tuple[str, ...]) -> str:
    here = Path(__file__).resolve().parent
    code = [_sha((here / s).read_bytes()) for s in _SOURCES]
    parts = [str(FORMAT), __version__, *code, _sha(text.encode()), str(path.resolve()), repr(choices),
             repr(tuple(package_paths))]
    return _sha("\0".join(parts).encode())


class _Unpickler(pickle.Unpickler):
    def find_class(self, module, name):
        if module.split(".")[0] == "numpy" and name in _NUMPY:
            return super().find_class(module, name)
        if module in _MODULES and isinstance(obj := super().find_class(module, name), type):
            return obj
        raise pickle.UnpicklingError(f"{module}.{name} is not part of a built arm")


def _file_record(resolver: PackageResolver, uri: str, path: Path) -> tuple[str, str, str]:
    """(URI, the file it resolves to, the SHA-256 of its bytes) of a mesh URI of the URDF at path."""
    f = resolver.resolve(uri, path.parent, str(path))
    return uri, str(f), _sha(f.read_bytes())


def _still_valid(files, path: Path, resolver: PackageResolver) -> bool:
    try:
        return all(_file_record(resolver, uri, path) == (uri, resolved, digest) for uri, resolved, digest in files)
    except (RobotError, OSError):
        return False


def cached_arm(file: Path, path: Path, resolver: PackageResolver) -> Arm | None:
    """The arm stored at ``file``, or None where there is none, it does not load, or a mesh
    file changed or resolves elsewhere."""
    try:
        entry = _Unpickler(io.BytesIO(file.read_bytes())).load()
        files, arm = entry["files"], entry["arm"]
    except Exception:  # noqa: BLE001 - any damaged or foreign cache file is computed again
        return None
    if not isinstance(arm, Arm) or not _still_valid(files, path, resolver):
        return None
    return arm


def load_arm(text: str, path: Path, choices: ModelChoices, package_paths: tuple[str, ...]) -> Arm:
    """``build_arm`` of a URDF text at ``path`` (parse, resolve and read its meshes), from
    the cache when it holds this very arm (module doc)."""
    resolver = PackageResolver(package_paths)
    try:
        file = cache_dir() / "model" / f"{arm_key(text, path, choices, package_paths)}.pkl"
    except OSError:             # the modules' source is not readable (a bytecode-only install): no cache
        file = None
    arm = cached_arm(file, path, resolver) if file is not None else None
    if arm is not None:
        return arm
    parsed = parse_urdf(text, str(path))
    meshes = load_meshes(parsed, path, resolver)
    arm = build_arm(parsed, meshes, choices, str(path))
    if file is not None:
        for g in arm.geoms:         # their hulls (qhull) and outer polytopes go into the entry too
            if g.shape.mesh is not None:
                g.shape.mesh.outer
        uris = dict.fromkeys(uri for _, uri, _scale in mesh_refs(parsed))
        files = [_file_record(resolver, uri, path) for uri in uris]
        write_cached(file, pickle.dumps({"files": files, "arm": arm}, protocol=pickle.HIGHEST_PROTOCOL))
    return arm
