"""Convex pieces of mesh obstacles on disk (quadsim.world.decompose): the shipped maps compile
and fly without CoACD, a mesh is decomposed once and then read back, and a cache file that is
not a whole entry of its own digest is rebuilt, never trusted."""

from __future__ import annotations

import json
import resource
import signal
import sys

import numpy as np
import pytest
import trimesh

from quadsim.world import decompose, load_world, shipped_maps
from quadsim.world.scene import compile_scene

BOUNDS = [0.0, 4.0, 0.0, 4.0, 0.0, 4.0]
REFRESH = ("compile its map with coacd installed (quadsim compile maps/NAME.json -o /tmp/scene.xml) and copy the "
           "entry it names from ~/.cache/quadsim/pieces (or $XDG_CACHE_HOME/quadsim/pieces) into quadsim/maps/pieces")


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """An empty user cache folder of entries; returns it."""
    folder = tmp_path / "pieces"
    monkeypatch.setattr(decompose, "user_folder", lambda: folder)
    return folder


@pytest.fixture
def no_coacd(monkeypatch):
    monkeypatch.setitem(sys.modules, "coacd", None)  # import coacd raises ImportError


@pytest.fixture
def coacd_calls(monkeypatch):
    """The real CoACD, counted: a list that grows by one a decomposition."""
    pytest.importorskip("coacd")
    calls, run = [], decompose._run_coacd

    def counted(*args):
        calls.append(args[2])
        return run(*args)

    monkeypatch.setattr(decompose, "_run_coacd", counted)
    return calls


def _mesh_map(tmp_path, mesh: trimesh.Trimesh, name="m.json"):
    """A map of one mesh obstacle, written beside its STL."""
    mesh.export(tmp_path / "l.stl")
    path = tmp_path / name
    path.write_text(json.dumps({"bounds": {"extents": BOUNDS}, "start": [3.5, 3.5, 1], "goal": [3.5, 3.0, 3],
                                "shapes": [{"type": "mesh", "name": "L", "file": "l.stl", "position": [1, 1, 0.5]}]}))
    return path


def _l_prism() -> trimesh.Trimesh:
    """An L-shaped prism (not convex): boxes [0,1]x[0,0.4]x[0,0.8] and [0,0.4]x[0,1]x[0,0.8]."""
    outline = np.array([[0, 0], [1, 0], [1, 0.4], [0.4, 0.4], [0.4, 1], [0, 1]], dtype=float)
    return trimesh.creation.extrude_triangulation(outline, [[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 5]], 0.8)


def _mesh_of(world):
    [mesh] = [s for s in world.shapes if s.type == "mesh"]
    return mesh


def _pieces_in_scene(model, name):
    return [model.geom(i).name for i in range(model.ngeom) if model.geom(i).name.startswith(f"{name}/")]


def test_every_shipped_mesh_has_its_pieces_shipped_and_every_shipped_entry_a_mesh():
    digests = set()
    for path in shipped_maps():
        for mesh in (s for s in load_world(path).shapes if s.type == "mesh"):
            if mesh.surface().is_convex:
                continue
            key = decompose.digest(mesh.local, mesh.faces)
            pieces = decompose.read_entry(decompose.SHIPPED / f"{key}{decompose.SUFFIX}", key)
            assert pieces is not None, f"{path.name}: no shipped pieces for {mesh.file} (digest {key}): {REFRESH}"
            digests.add(key)
    shipped = {p.name.removesuffix(decompose.SUFFIX) for p in decompose.SHIPPED.iterdir()}
    assert shipped == digests, f"entries of no shipped mesh: {sorted(shipped - digests)}"


def test_without_coacd_the_arch_compiles_and_flies_to_the_goal(tmp_path, run_cli, cache, no_coacd):
    code, out, err = run_cli("compile", "maps/arch.json", "-o", tmp_path / "arch.xml")
    assert code == 0, err
    assert len(_pieces_in_scene(compile_scene(load_world("arch")), "arch")) >= 2
    code, out, err = run_cli("fly", "arch", "--json")
    assert code == 0, err
    assert json.loads(out)["status"] == "reached_goal"
    assert not cache.exists()  # the shipped entry served: nothing decomposed, nothing written


def test_a_mesh_is_decomposed_once_then_read_back(tmp_path, cache, coacd_calls):
    path = _mesh_map(tmp_path, _l_prism())
    first = _mesh_of(load_world(path)).convex_pieces()
    assert coacd_calls == ["L"] and len(list(cache.glob("*.npz"))) == 1
    again = compile_scene(load_world(path))  # a fresh load, as the next process's
    assert coacd_calls == ["L"] and len(_pieces_in_scene(again, "L")) == len(first) >= 2
    for a, b in zip(first, _mesh_of(load_world(path)).convex_pieces(), strict=True):
        assert np.array_equal(a, b)
    # The same triangles numbered otherwise (another reader, vertices and faces permuted): the same entry.
    mesh = _mesh_of(load_world(path))
    rng = np.random.default_rng(0)
    perm, order = rng.permutation(len(mesh.local)), rng.permutation(len(mesh.faces))
    renumbered = np.argsort(perm)[mesh.faces[order]]
    assert decompose.digest(mesh.local[perm], renumbered) == decompose.digest(mesh.local, mesh.faces)
    # Other triangles (scaled) or other settings: another entry.
    assert decompose.digest(mesh.local * 1.01, mesh.faces) != decompose.digest(mesh.local, mesh.faces)
    key = decompose.digest(mesh.local, mesh.faces)
    with pytest.MonkeyPatch.context() as m:
        m.setitem(decompose.SETTINGS, "threshold", 0.05)
        assert decompose.digest(mesh.local, mesh.faces) != key


def _damaged(kind: str, good: bytes, key: str, other: bytes) -> bytes:
    """The bytes of a cache file that is not a whole entry filed under `key`."""
    import io

    def entry(digest=key, counts=(4, 4), vertices=None):
        buffer = io.BytesIO()
        v = np.zeros((sum(counts), 3)) if vertices is None else vertices
        np.savez(buffer, digest=np.array(digest), counts=np.array(counts, dtype=np.int64), vertices=v)
        return buffer.getvalue()

    return {"garbage": b"\x00not a zip file" * 10,
            "truncated": good[:len(good) // 2],
            "empty": b"",
            "another mesh's": other,
            "counts not the vertices": entry(counts=(4, 5), vertices=np.zeros((8, 3))),
            "a piece of 3 vertices": entry(counts=(3, 5)),
            "non-finite": entry(vertices=np.full((8, 3), np.nan)),
            "digest of another": entry(digest="0" * 64)}[kind]


@pytest.fixture(scope="module")
def l_pieces():
    """The L prism's pieces, decomposed by CoACD once for the tests below."""
    pytest.importorskip("coacd")
    mesh = _l_prism()
    return decompose._run_coacd(mesh.vertices, mesh.faces.astype(np.int64), "L", "l.stl")


@pytest.mark.parametrize("kind", ["garbage", "truncated", "empty", "another mesh's", "counts not the vertices",
                                  "a piece of 3 vertices", "non-finite", "digest of another"])
def test_a_damaged_or_foreign_cache_file_is_rebuilt_not_trusted(tmp_path, cache, monkeypatch, l_pieces, kind):
    calls = []
    monkeypatch.setattr(decompose, "_run_coacd", lambda *args: calls.append(args[2]) or l_pieces)  # CoACD's answer
    path = _mesh_map(tmp_path, _l_prism())
    mesh = _mesh_of(load_world(path))
    key = decompose.digest(mesh.local, mesh.faces)
    first = mesh.convex_pieces()
    entry = cache / f"{key}{decompose.SUFFIX}"
    arch = next(decompose.SHIPPED.glob(f"*{decompose.SUFFIX}")).read_bytes()  # a whole entry, of the arch
    entry.write_bytes(_damaged(kind, entry.read_bytes(), key, arch))
    assert decompose.read_entry(entry, key) is None
    rebuilt = _mesh_of(load_world(path)).convex_pieces()
    assert calls == ["L", "L"]  # decomposed again, not read
    assert len(rebuilt) == len(first) and all(np.array_equal(a, b) for a, b in zip(rebuilt, first))
    assert decompose.read_entry(entry, key) is not None  # replaced by a whole entry


def test_an_entry_is_written_whole_or_not_at_all(tmp_path):
    """A write cut short (the file-size limit here, a full disk or a kill alike) leaves no entry
    and no temporary; the decomposition is still returned."""
    pieces = [np.random.default_rng(0).uniform(size=(40, 3)) for _ in range(8)]  # ~8 kB an entry
    folder, key = tmp_path / "pieces", "ab" * 32
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    previous = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails (EFBIG), not kills
    resource.setrlimit(resource.RLIMIT_FSIZE, (4096, hard))
    try:
        decompose._write_entry(folder, key, pieces)
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))
        signal.signal(signal.SIGXFSZ, previous)
    assert list(folder.iterdir()) == []
    decompose._write_entry(folder, key, pieces)
    read = decompose.read_entry(folder / f"{key}{decompose.SUFFIX}", key)
    assert [p.tolist() for p in read] == [p.tolist() for p in pieces]
