"""Obstacles beyond boxes: cylinders, spheres, capsules, hoops and triangle meshes.

Every shape answers what the stages downstream ask of an obstacle, in world-frame metres:
`distance(points)` to the solid (0 inside; the planner's voxels, the start/goal check and the
clearance metric), `bounding_box()` (where to look) and `surface()` (triangles to draw).
Compiling them to MuJoCo geoms is scene.py's job; validating map input is schema.py's.
trimesh (for the drawn surfaces) is imported on first use, so loading a map stays fast.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from quadsim.world import decompose

if TYPE_CHECKING:
    import trimesh

# Points x triangles evaluated at once by the mesh distance (about 100 MB of temporaries).
_MESH_CHUNK = 500_000
# Tessellation of the drawn surfaces (the planner and MuJoCo use the exact shapes).
_SECTIONS = 48
# Segments of the capsule ring a hoop collides as in MuJoCo: the chords sag R (1 - cos(pi/n))
# inside the tube's centre circle, 0.2 % of R at 48.
HOOP_SEGMENTS = 48


_VOXEL_CHUNK = 1 << 20  # voxel centres tested against a primitive at once


def grid_window(axes: list[np.ndarray], lo: np.ndarray, hi: np.ndarray) -> tuple[slice, ...] | None:
    """Slices of the sorted voxel-centre coordinates `axes` (3 arrays, m) that lie in the box
    lo..hi (m), or None if none do."""
    sl = tuple(slice(int(np.searchsorted(ax, lo[a], side="left")), int(np.searchsorted(ax, hi[a], side="right")))
               for a, ax in enumerate(axes))
    return None if any(s.stop <= s.start for s in sl) else sl


def _centres(xs, ys, zs) -> np.ndarray:
    return np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), axis=-1).reshape(-1, 3)


def _within_by_distance(shape, axes: list[np.ndarray], margin: float) -> np.ndarray:
    """(len(axes[0]), len(axes[1]), len(axes[2])) bool: which voxel centres of the grid `axes`
    (m) lie within `margin` (m) of the shape, tested in x slabs of a bounded number of voxels."""
    xs, ys, zs = axes
    out = np.empty((len(xs), len(ys), len(zs)), dtype=bool)
    step = max(1, _VOXEL_CHUNK // (len(ys) * len(zs)))
    for i in range(0, len(xs), step):
        near = shape.distance(_centres(xs[i:i + step], ys, zs)) <= margin
        out[i:i + step] = near.reshape(-1, len(ys), len(zs))
    return out


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _axial_radial(points: np.ndarray, center: np.ndarray, axis: np.ndarray):
    """(N,) signed distance along `axis` from `center` and (N,) distance from the axis line."""
    d = np.atleast_2d(points) - center
    a = d @ axis
    rho = np.sqrt(np.maximum((d * d).sum(-1) - a * a, 0.0))
    return a, rho


def _align_z(axis: np.ndarray, center: np.ndarray) -> np.ndarray:
    """4 x 4 transform taking the z axis to `axis` and the origin to `center`."""
    import trimesh

    t = trimesh.geometry.align_vectors([0.0, 0.0, 1.0], axis)
    t[:3, 3] = center
    return t


def _circle_extent(axis: np.ndarray, radius: float) -> np.ndarray:
    """(3,) half-extents per world axis of a circle of `radius` normal to unit `axis`."""
    return radius * np.sqrt(np.maximum(1.0 - axis * axis, 0.0))


@dataclass(frozen=True, eq=False)
class Cylinder:
    """A solid cylinder: center (3,) m, radius m, height m along unit axis (3,)."""

    name: str
    color: np.ndarray
    center: np.ndarray
    radius: float
    height: float
    axis: np.ndarray
    type: ClassVar[str] = "cylinder"
    voxels_within = _within_by_distance

    def distance(self, points: np.ndarray) -> np.ndarray:
        a, rho = _axial_radial(points, self.center, self.axis)
        dr = np.maximum(rho - self.radius, 0.0)
        da = np.maximum(np.abs(a) - self.height / 2, 0.0)
        return np.hypot(dr, da)

    def bounding_box(self):
        half = np.abs(self.axis) * self.height / 2 + _circle_extent(self.axis, self.radius)
        return self.center - half, self.center + half

    def surface(self) -> "trimesh.Trimesh":
        import trimesh

        return trimesh.creation.cylinder(radius=self.radius, height=self.height, sections=_SECTIONS,
                                         transform=_align_z(self.axis, self.center))


@dataclass(frozen=True, eq=False)
class Sphere:
    """A solid ball: center (3,) m, radius m."""

    name: str
    color: np.ndarray
    center: np.ndarray
    radius: float
    type: ClassVar[str] = "sphere"
    voxels_within = _within_by_distance

    def distance(self, points: np.ndarray) -> np.ndarray:
        return np.maximum(np.linalg.norm(np.atleast_2d(points) - self.center, axis=1) - self.radius, 0.0)

    def bounding_box(self):
        return self.center - self.radius, self.center + self.radius

    def surface(self) -> "trimesh.Trimesh":
        import trimesh

        return trimesh.creation.icosphere(subdivisions=3, radius=self.radius).apply_translation(self.center)


@dataclass(frozen=True, eq=False)
class Capsule:
    """The points within radius m of the segment start-end ((3,) m each; the map's from/to)."""

    name: str
    color: np.ndarray
    start: np.ndarray
    end: np.ndarray
    radius: float
    type: ClassVar[str] = "capsule"
    voxels_within = _within_by_distance

    def distance(self, points: np.ndarray) -> np.ndarray:
        d = _edge_distance(np.atleast_2d(points), self.start[None], self.end[None])[:, 0]
        return np.maximum(d - self.radius, 0.0)

    def bounding_box(self):
        return np.minimum(self.start, self.end) - self.radius, np.maximum(self.start, self.end) + self.radius

    def surface(self) -> "trimesh.Trimesh":
        import trimesh

        axis = self.end - self.start
        length = float(np.linalg.norm(axis))
        direction = _unit(axis) if length > 0 else np.array([0.0, 0.0, 1.0])
        return trimesh.creation.capsule(height=length, radius=self.radius, count=[_SECTIONS, _SECTIONS],
                                        transform=_align_z(direction, (self.start + self.end) / 2))


@dataclass(frozen=True, eq=False)
class Hoop:
    """A torus: the points within thickness / 2 m of the circle of radius m about center (3,) m
    in the plane normal to unit normal (3,). radius is to the tube's centre line; thickness is
    the tube's diameter."""

    name: str
    color: np.ndarray
    center: np.ndarray
    radius: float
    thickness: float
    normal: np.ndarray
    type: ClassVar[str] = "hoop"
    voxels_within = _within_by_distance

    def distance(self, points: np.ndarray) -> np.ndarray:
        a, rho = _axial_radial(points, self.center, self.normal)
        return np.maximum(np.hypot(rho - self.radius, a) - self.thickness / 2, 0.0)

    def bounding_box(self):
        half = _circle_extent(self.normal, self.radius) + self.thickness / 2
        return self.center - half, self.center + half

    def surface(self) -> "trimesh.Trimesh":
        import trimesh

        return trimesh.creation.torus(self.radius, self.thickness / 2, major_sections=2 * _SECTIONS,
                                      minor_sections=_SECTIONS // 3,
                                      transform=_align_z(self.normal, self.center))

    def ring_segments(self, n: int = HOOP_SEGMENTS) -> np.ndarray:
        """(n, 2, 3) m: the chords of the centre circle that MuJoCo collides as capsules."""
        u = _unit(np.cross(self.normal, [1.0, 0.0, 0.0] if abs(self.normal[0]) < 0.9 else [0.0, 1.0, 0.0]))
        v = np.cross(self.normal, u)
        phi = 2 * np.pi * np.arange(n + 1) / n
        ring = self.center + self.radius * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v)
        return np.stack([ring[:-1], ring[1:]], axis=1)


@dataclass(frozen=True, eq=False)
class Mesh:
    """A closed triangle mesh. vertices: (V, 3) world-frame metres, `local @ rotation.T +
    position`; local: (V, 3) the file's vertices scaled, m; rotation: (3, 3); position: (3,) m;
    faces: (F, 3) int, wound outward. file: the path it was read from."""

    name: str
    color: np.ndarray
    file: str
    vertices: np.ndarray
    faces: np.ndarray
    local: np.ndarray
    rotation: np.ndarray
    position: np.ndarray
    type: ClassVar[str] = "mesh"

    def distance(self, points: np.ndarray) -> np.ndarray:
        """0 inside (winding number above 1/2), else the distance to the nearest triangle."""
        points = np.atleast_2d(np.asarray(points, dtype=float))
        tri = self.vertices[self.faces]  # (F, 3, 3)
        step = max(1, _MESH_CHUNK // len(tri))
        out = np.empty(len(points))
        for i in range(0, len(points), step):
            p = points[i:i + step]
            d = _triangle_distance(p, tri)
            out[i:i + step] = np.where(_winding_number(p, tri) > 0.5, 0.0, d)
        return out

    def bounding_box(self):
        return self.vertices.min(axis=0), self.vertices.max(axis=0)

    def voxels_within(self, axes: list[np.ndarray], margin: float) -> np.ndarray:
        """As `_within_by_distance`, faster: the band of centres within margin of the surface,
        triangle by triangle over each one's own box, then the inside. With margin at least half
        the voxel edge, no voxel-to-voxel step outside the band crosses the surface, so each
        6-connected region outside the band is inside or outside as a whole: one winding number
        a region decides it. Otherwise every centre outside the band gets its own."""
        from scipy import ndimage

        shape = tuple(len(a) for a in axes)
        band = np.zeros(shape, dtype=bool)
        for t in self.vertices[self.faces]:
            sl = grid_window(axes, t.min(axis=0) - margin, t.max(axis=0) + margin)
            if sl is not None:
                centres = _centres(*(axes[a][sl[a]] for a in range(3)))
                band[sl] |= (_triangle_distance(centres, t[None]) <= margin).reshape(band[sl].shape)
        step = [float(a[1] - a[0]) if len(a) > 1 else 0.0 for a in axes]
        tri = self.vertices[self.faces]
        if margin >= max(step) / 2:
            labels, n = ndimage.label(~band)
            inside = np.zeros(n + 1, dtype=bool)
            if n:
                first = ndimage.minimum_position(np.arange(labels.size).reshape(shape), labels, range(1, n + 1))
                pts = np.array([[axes[a][ijk[a]] for a in range(3)] for ijk in first])
                inside[1:] = _winding_number(pts, tri) > 0.5
            return band | inside[labels]
        out = band.copy()
        rest = np.flatnonzero(~band.ravel())
        chunk = max(1, _MESH_CHUNK // len(tri))
        for i in range(0, len(rest), chunk):
            idx = np.unravel_index(rest[i:i + chunk], shape)
            out[idx] = _winding_number(np.column_stack([axes[a][idx[a]] for a in range(3)]), tri) > 0.5
        return out

    def surface(self) -> "trimesh.Trimesh":
        import trimesh

        return trimesh.Trimesh(self.vertices, self.faces, process=False)

    def convex_pieces(self) -> list[np.ndarray]:
        """World-frame vertex sets ((k, 3) m) whose convex hulls make up the mesh, for MuJoCo,
        which collides with the hull of each mesh geom. A convex mesh is its own piece; any
        other is cut into pieces by CoACD at quadsim.world.decompose.SETTINGS (once a machine
        per mesh and scale, the shipped maps' meshes ready-made; the pieces then move with the
        mesh). The hulls stand out of the mesh by up to about the settings' threshold times
        its size (3.8 cm on the shipped 3.9 m arch), which the planner's margin covers."""
        if self.surface().is_convex:
            return [self.vertices]
        pieces = decompose.convex_pieces(self.local, self.faces, self.name, self.file)
        return [p @ self.rotation.T + self.position for p in pieces]


def _winding_number(points: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """(N,) generalised winding number of a closed mesh about each point (1 inside, 0 outside):
    the triangles' signed solid angles (Van Oosterom and Strackee) over 4 pi."""
    (ax, ay, az), (bx, by, bz), (cx, cy, cz) = (
        [tri[None, :, k, i] - points[:, None, i] for i in range(3)] for k in range(3))  # (N, F) each
    la, lb, lc = np.sqrt(ax * ax + ay * ay + az * az), np.sqrt(bx * bx + by * by + bz * bz), \
        np.sqrt(cx * cx + cy * cy + cz * cz)
    det = ax * (by * cz - bz * cy) + ay * (bz * cx - bx * cz) + az * (bx * cy - by * cx)
    den = la * lb * lc + (ax * bx + ay * by + az * bz) * lc + (bx * cx + by * cy + bz * cz) * la \
        + (cx * ax + cy * ay + cz * az) * lb
    return np.arctan2(det, den).sum(axis=1) / (2 * np.pi)


def _triangle_distance(points: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """(N,) distance from each point to the nearest of the (F, 3, 3) triangles: to the plane
    where the point projects inside a triangle, else to the nearest of its edges."""
    a, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]  # (F, 3)
    n = np.cross(e1, e2)
    n2 = np.maximum((n * n).sum(-1), 1e-300)  # = d11 d22 - d12^2
    d11, d12, d22 = (e1 * e1).sum(-1), (e1 * e2).sum(-1), (e2 * e2).sum(-1)
    p = points @ np.column_stack([e1.T, e2.T, n.T])  # (N, 3F): p . e1, p . e2, p . n
    off = np.concatenate([(a * e1).sum(-1), (a * e2).sum(-1), (a * n).sum(-1)])
    f = len(tri)
    p1, p2, pn = np.split(p - off, [f, 2 * f], axis=1)  # (N, F) each: (point - a) . e1, e2, n
    v = (d22 * p1 - d12 * p2) / n2  # barycentric coordinates of the projection on the plane
    w = (d11 * p2 - d12 * p1) / n2
    inside = (v >= 0) & (w >= 0) & (v + w <= 1)
    edges = np.minimum(np.minimum(_edge_distance(points, tri[:, 0], tri[:, 1]),
                                  _edge_distance(points, tri[:, 1], tri[:, 2])),
                       _edge_distance(points, tri[:, 2], tri[:, 0]))
    return np.where(inside, np.abs(pn) / np.sqrt(n2), edges).min(axis=1)


def _edge_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N, F) distance from each point to each segment a[f]-b[f], through
    |p - (a + t ab)|^2 = |p - a|^2 - 2 t (p - a) . ab + t^2 |ab|^2 with t clipped to [0, 1]."""
    ab = b - a
    ab2 = np.maximum((ab * ab).sum(-1), 1e-300)
    along = points @ ab.T - (a * ab).sum(-1)  # (p - a) . ab
    t = np.clip(along / ab2, 0.0, 1.0)
    pa2 = (points * points).sum(-1)[:, None] - 2 * points @ a.T + (a * a).sum(-1)
    return np.sqrt(np.maximum(pa2 - 2 * t * along + t * t * ab2, 0.0))


Shape = Cylinder | Sphere | Capsule | Hoop | Mesh


def is_closed(mesh: "trimesh.Trimesh") -> bool:
    """Watertight with consistent winding: what the inside test and the decomposition need."""
    return bool(mesh.is_watertight and mesh.is_winding_consistent)
