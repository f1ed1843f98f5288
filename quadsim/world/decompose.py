"""Convex pieces of a non-convex mesh obstacle (CoACD), kept on disk so that each mesh is
decomposed once a machine, not once a process.

MuJoCo collides with the convex hull of each mesh geom, so a non-convex mesh enters the scene
as the pieces CoACD cuts it into: seconds of CPU a mesh. The pieces are filed under a digest
of all they depend on: the mesh's triangles (the scaled file's, taken in an order of their own
so that how a reader numbers vertices and faces does not matter) and the settings CoACD runs
with (SETTINGS). An entry is looked up in the package's own folder first (SHIPPED: the shipped
maps' meshes, so that they fly without CoACD installed), then in the user's cache folder
(quadsim.atomic.cache_folder("pieces")); on a miss CoACD (the `meshes` extra) decomposes the
mesh and the entry is written there atomically. An entry is used only when it names the
digest it is filed under and holds well-formed pieces: any other file (truncated, corrupt,
another mesh's) is decomposed afresh and replaced, never trusted. Refreshing SHIPPED after a
shipped mesh changes: compile its map with CoACD installed and copy the new entry from the
cache folder (tests/test_decompose.py names the file).
"""

from __future__ import annotations

import hashlib
import io
import json
from pathlib import Path

import numpy as np

from quadsim.atomic import cache_folder, write_atomically
from quadsim.errors import MapError, QuadsimError

# CoACD's settings. The input is a validated closed manifold, so no remeshing; a shallower
# search than the defaults (a third of the time on the arch, same pieces). threshold: the
# concavity tolerance, a fraction of the mesh's size.
SETTINGS = {"threshold": 0.03, "preprocess_mode": "off", "resolution": 1000, "mcts_iterations": 60,
            "mcts_max_depth": 2, "seed": 0}
SHIPPED = Path(__file__).parents[1] / "maps" / "pieces"  # beside the shipped maps (quadsim.world.files.MAPS_DIR)
SUFFIX = ".npz"
_FORMAT = "quadsim convex pieces 1"  # digested too: a new layout of the entries misses the old ones
_FIELDS = {"digest", "counts", "vertices"}


def convex_pieces(local: np.ndarray, faces: np.ndarray, name: str, file: str) -> list[np.ndarray]:
    """The convex pieces ((k, 3) vertex sets, in the frame of `local`, m) of the closed mesh
    of vertices `local` (V, 3) m and outward-wound `faces` (F, 3), read from the cache or
    decomposed by CoACD and cached. name and file say which shape an error is about."""
    key = digest(local, faces)
    for folder in (SHIPPED, user_folder()):
        pieces = read_entry(folder / f"{key}{SUFFIX}", key)
        if pieces is not None:
            return pieces
    pieces = _run_coacd(local, faces, name, file)
    _write_entry(user_folder(), key, pieces)
    return pieces


def digest(local: np.ndarray, faces: np.ndarray) -> str:
    """The hex digest an entry is filed under: the settings and the mesh's triangles, each
    turned to start at its lexicographically least vertex (its winding kept), then sorted."""
    tri = np.asarray(local, dtype=np.float64)[np.asarray(faces)] + 0.0  # + 0.0: -0.0 digests as 0.0
    corners = tri.reshape(-1, 3)
    rank = np.empty(len(corners), dtype=np.int64)
    rank[np.lexsort(corners.T[::-1])] = np.arange(len(corners))
    first = rank.reshape(-1, 3).argmin(axis=1)
    turned = np.take_along_axis(tri, ((first[:, None] + np.arange(3)) % 3)[:, :, None], axis=1).reshape(-1, 9)
    rows = np.ascontiguousarray(turned[np.lexsort(turned.T[::-1])])
    h = hashlib.sha256(json.dumps([_FORMAT, SETTINGS], sort_keys=True).encode())
    h.update(rows.astype("<f8").tobytes())
    return h.hexdigest()


def user_folder() -> Path:
    """The user's folder of entries (quadsim.atomic.cache_folder)."""
    return cache_folder("pieces")


def read_entry(path: Path, key: str) -> list[np.ndarray] | None:
    """The pieces in the entry at `path` when it is one, filed under `key`; else None (no file,
    unreadable, not an entry, another digest's, malformed pieces)."""
    try:
        with np.load(path, allow_pickle=False) as entry:
            if set(entry.files) != _FIELDS:
                return None
            filed, counts, vertices = entry["digest"], entry["counts"], entry["vertices"]
    except Exception:  # a missing or damaged file of any kind is a miss, rebuilt by the caller
        return None
    if filed.shape != () or str(filed) != key or counts.ndim != 1 or counts.dtype.kind != "i" or len(counts) == 0:
        return None
    if vertices.dtype != np.float64 or vertices.ndim != 2 or vertices.shape[1] != 3:
        return None
    if (counts < 4).any() or int(counts.sum()) != len(vertices) or not np.isfinite(vertices).all():
        return None  # a piece is a solid: 4 vertices at least
    return np.split(vertices, np.cumsum(counts)[:-1])


def _write_entry(folder: Path, key: str, pieces: list[np.ndarray]) -> None:
    buffer = io.BytesIO()
    np.savez(buffer, digest=np.array(key), counts=np.array([len(p) for p in pieces], dtype=np.int64),
             vertices=np.concatenate(pieces).astype(np.float64))
    try:
        folder.mkdir(parents=True, exist_ok=True)
        write_atomically(folder / f"{key}{SUFFIX}", buffer.getvalue())
    except (OSError, QuadsimError):  # no cache where none can be written: the next process decomposes again
        pass


def _run_coacd(local: np.ndarray, faces: np.ndarray, name: str, file: str) -> list[np.ndarray]:
    try:
        import coacd
    except ImportError:
        raise MapError(f"{file}: mesh shape '{name}' is not convex; MuJoCo collides with convex pieces, "
                       f"and decomposing it needs coacd: pip install 'quadsim[meshes]'") from None
    coacd.set_log_level("error")
    parts = coacd.run_coacd(coacd.Mesh(np.asarray(local, dtype=float), np.asarray(faces, dtype=np.int64)),
                            **SETTINGS)
    return [np.asarray(vertices, dtype=float) for vertices, _ in parts]
