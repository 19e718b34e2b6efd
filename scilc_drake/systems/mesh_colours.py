"""Collada (.dae) visual meshes as glTF, so Meshcat draws them in their own colours.

Drake 1.51's Meshcat sends a ``.dae`` as bare geometry with one material of
the geometry's diffuse colour (Drake's default grey: the file's materials are
lost), an ``.obj`` with an ``mtllib`` and a ``.gltf`` with their materials,
and a ``.glb`` not at all (``geometry/meshcat.cc``,
``MeshcatShapeReifier::ImplementGeometry``). So a robot's ``.dae`` visuals
(the Franka Panda's) are converted once to a self-contained ``.gltf`` (its
buffers and textures embedded as data URIs) by trimesh (pycollada reads the
``.dae``), cached, and the model's visual ``<mesh>`` pointed at the cached
file. Only what is drawn changes: :class:`~scilc_drake.systems.visualization.ArmScene`
asks for it; the simulated plant keeps the ``.dae`` files (visual geometry
does not enter the dynamics either way).

- **The cache**: ``$XDG_CACHE_HOME/scilc-drake/meshes/`` (else
  ``~/.cache/scilc-drake/meshes/``), one ``HASH.gltf`` per source, HASH the
  SHA-256 of the source file's bytes and of the converter's version (this
  module's :data:`CONVERTER_VERSION`, trimesh's and pycollada's). The folder
  is locked while a process converts into it (``.lock``, waiting up to
  :data:`LOCK_WAIT_S` for another's turn) and identified (``.scilc.json``,
  kind ``mesh-cache``: a folder of another kind is refused); an entry is
  written beside and renamed over, so a reader never sees half of one, and
  the only files ever removed are a killed writer's day-old temporaries of
  exactly those names. An entry carries the
  SHA-256 of its buffers (``asset.extras``): a truncated or corrupt entry is
  found when it is read and rebuilt.
- **Bounds**: a source larger than :data:`MAX_SOURCE_BYTES` is not read
  (its size is checked on the opened file before anything is read); it keeps
  the ``.dae``.
- **Turning it off**: ``SCILC_MESH_COLOURS=0`` (or ``off``, ``no``,
  ``false``) in the environment: the ``.dae`` files are drawn as before.
- Without trimesh and pycollada (the ``robots`` extra), or when a conversion
  fails, the model is drawn as before (grey), with one warning line
  (logger ``scilc_drake.systems.robot``) per model and process.

glTF is y-up and Meshcat turns every glTF by +90 degrees about x to Drake's
z-up (``meshcat.js``: ``makeRotationX(Math.PI/2)``), while it takes a
``.dae``'s vertices as they are (its ``<up_axis>`` and ``<unit>`` ignored:
``merge_geometries`` starts from the Collada root's matrix before the
loader's turn is applied). The converted scene is turned by -90 degrees
about x first, so the glTF lands where the ``.dae`` was drawn.
"""

from __future__ import annotations

import base64
import hashlib
import importlib.metadata
import importlib.util
import io
import json
import os
import re
import time
from pathlib import Path

import numpy as np

from scilc_drake.core.errors import InputError
from scilc_drake.core.files import read_user_file
from scilc_drake.core.results import RunFolderError, RunFolderLock, atomic_write

# Bumped whenever the conversion's output changes: old entries are then not used.
CONVERTER_VERSION = 1
# The largest source mesh read (the Panda's largest .dae: 1.7 MB).
MAX_SOURCE_BYTES = 50_000_000
# The largest cache entry read back (a .gltf of a 50 MB .dae stays below it).
MAX_ENTRY_BYTES = 200_000_000
ENVIRONMENT_SWITCH = "SCILC_MESH_COLOURS"
CACHE_KIND = "mesh-cache"  # the cache folder's identity (.scilc.json)
# how long a process waits for another's conversion (the Panda's ten meshes
# take ~3 s) before drawing grey
LOCK_WAIT_S = 120.0
# atomic_write's temporary names in the cache: "." + the entry's name + a suffix
_TEMPORARY = re.compile(r"\.[0-9a-f]{64}\.gltf\.[A-Za-z0-9_]+")
_OFF = ("0", "off", "no", "false")
_EXTRAS_KEY = "scilc_drake"
# Turns the glTF's y-up into the z-up Meshcat shows a .dae in (a -90 degree
# turn about x, undone by Meshcat's +90).
_Y_UP = np.array(
    [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, -1.0, 0.0, 0.0], [0, 0, 0, 1.0]]
)


class ConversionError(Exception):
    """A mesh that was not converted (the message says why, in one line)."""


def enabled() -> bool:
    """False when ``SCILC_MESH_COLOURS`` turns the conversion off."""
    return os.environ.get(ENVIRONMENT_SWITCH, "").strip().lower() not in _OFF


def missing_converter() -> str | None:
    """None when trimesh and pycollada are installed; else what to install.

    Looked up without importing them (a cached entry needs neither imported).
    """
    missing = [
        name
        for name in ("trimesh", "collada")
        if importlib.util.find_spec(name) is None
    ]
    if not missing:
        return None
    names = {"trimesh": "trimesh", "collada": "pycollada"}
    return (
        " and ".join(names[name] for name in missing)
        + " not installed (pip install 'scilc-drake[robots]')"
    )


def cache_folder() -> Path:
    """``$XDG_CACHE_HOME/scilc-drake/meshes`` (else ``~/.cache/...``)."""
    base = os.environ.get("XDG_CACHE_HOME", "").strip()
    root = Path(base) if base and Path(base).is_absolute() else Path.home() / ".cache"
    return root / "scilc-drake" / "meshes"


def _version(distribution: str) -> str:
    try:
        return importlib.metadata.version(distribution)
    except importlib.metadata.PackageNotFoundError:
        return "none"


def cache_key(data: bytes) -> str:
    """The SHA-256 (hex) of the source's bytes and of the converter's versions."""
    digest = hashlib.sha256()
    digest.update(
        f"scilc-drake dae->gltf {CONVERTER_VERSION} trimesh {_version('trimesh')} "
        f"pycollada {_version('pycollada')}\n".encode()
    )
    digest.update(data)
    return digest.hexdigest()


def coloured_mesh(source: Path, folder: Path | None = None) -> Path:
    """The cached glTF of the ``.dae`` ``source`` (converted now when missing).

    Args:
        source: the ``.dae`` file.
        folder: the cache folder (default :func:`cache_folder`).

    Raises:
        ConversionError: not converted (too large, unreadable, not Collada,
            no mesh in it, the cache not writable), one line.
    """
    try:
        data = read_user_file(source, "mesh", MAX_SOURCE_BYTES, binary=True)
    except InputError as error:
        raise ConversionError(str(error)) from None
    key = cache_key(data)
    folder = folder or cache_folder()
    entry = folder / f"{key}.gltf"
    if valid_entry(entry, key):  # reading a whole entry needs no lock
        return entry
    try:
        # the cache is locked while one process writes it, and identified
        # (.scilc.json: a mesh cache); another process waits its turn, then
        # finds the entry made
        with RunFolderLock(folder, kind=CACHE_KIND, wait_s=LOCK_WAIT_S):
            if valid_entry(entry, key):
                return entry
            text = convert(data, source)
            atomic_write(entry, lambda stream: stream.write(text.encode()))
            _remove_stale_temporaries(folder)
    except RunFolderError as error:
        raise ConversionError(f"mesh cache: {error}") from None
    except OSError as error:
        raise ConversionError(
            f"cannot write the mesh cache {folder}: {error.strerror or error}"
        ) from None
    return entry


def valid_entry(entry: Path, key: str) -> bool:
    """Whether ``entry`` is a whole glTF made from the source of ``key``.

    Its JSON parses, it names ``key``, and every buffer decodes to its
    ``byteLength`` and to the SHA-256 recorded when it was written: a
    truncated, corrupt or foreign file is not used.
    """
    try:
        text = read_user_file(entry, "mesh cache entry", MAX_ENTRY_BYTES)
        gltf = json.loads(text)
        extras = gltf["asset"]["extras"][_EXTRAS_KEY]
        if extras["source_sha256"] != key:
            return False
        return extras["buffers_sha256"] == _buffers_digest(gltf)
    except (InputError, ValueError, KeyError, TypeError):
        return False


def _buffers_digest(gltf: dict) -> str:
    digest = hashlib.sha256()
    for buffer in gltf["buffers"]:
        header, _, payload = buffer["uri"].partition(";base64,")
        if not header.startswith("data:") or not payload:
            raise ValueError("a buffer is not embedded")
        data = base64.b64decode(payload, validate=True)
        if len(data) != buffer["byteLength"]:
            raise ValueError("a buffer's length is not its byteLength")
        digest.update(data)
    return digest.hexdigest()


def convert(data: bytes, source: Path) -> str:
    """A self-contained glTF (text) of the Collada ``data`` (read from ``source``:
    textures are looked up beside it), turned to glTF's y-up."""
    import trimesh  # the robots extra (with pycollada)

    try:
        scene = trimesh.load(
            io.BytesIO(data),
            file_type="dae",
            force="scene",
            resolver=trimesh.resolvers.FilePathResolver(str(source.parent)),
        )
        if not scene.geometry:
            raise ConversionError(f"{source.name} holds no mesh")
        scene.apply_transform(_Y_UP)
        files = trimesh.exchange.gltf.export_gltf(
            scene, embed_buffers=True, include_normals=True
        )
    except ConversionError:
        raise
    except Exception as error:  # pycollada's and trimesh's own errors on bad files
        message = " ".join(str(error).split())[:200]
        raise ConversionError(
            f"{source.name} not converted ({type(error).__name__}: {message})"
        ) from None
    gltf = json.loads(files["model.gltf"])
    for material in gltf.get("materials", []):
        # Meshcat draws a .dae's faces from both sides (DoubleSide): so here
        material["doubleSided"] = True
    extras = gltf["asset"].setdefault("extras", {})
    extras[_EXTRAS_KEY] = {
        "source_sha256": cache_key(data),
        "source_name": source.name,
        "buffers_sha256": _buffers_digest(gltf),
    }
    return json.dumps(gltf, separators=(",", ":"))


def _remove_stale_temporaries(folder: Path, age_s: float = 86400.0) -> None:
    """Temporary files a killed writer left (``.HASH.gltf.XXXXXXXX``, the
    names :func:`~scilc_drake.core.results.atomic_write` gives, a day old);
    nothing else in the folder is touched."""
    now = time.time()
    for path in folder.glob(".*.gltf.*"):
        if not _TEMPORARY.fullmatch(path.name) or path.is_symlink():
            continue
        try:
            if now - path.stat().st_mtime > age_s:
                path.unlink()
        except OSError:
            pass


def describe_failures(failures: list[tuple[str, str]]) -> str:
    """One line for the meshes kept as .dae: how many, and the first reason."""
    count = len(failures)
    first = failures[0][1]
    return (
        f"{count} visual mesh{'es' if count > 1 else ''} drawn without their "
        f"colours (grey): {first}" + (f" (and {count - 1} more)" if count > 1 else "")
    )


__all__ = [
    "CONVERTER_VERSION",
    "ENVIRONMENT_SWITCH",
    "MAX_SOURCE_BYTES",
    "ConversionError",
    "cache_folder",
    "cache_key",
    "coloured_mesh",
    "convert",
    "describe_failures",
    "enabled",
    "missing_converter",
    "valid_entry",
]
