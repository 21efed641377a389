"""Low-poly triangle meshes of the primitives that every scene object is built from (pure numpy).

A :class:`Mesh` holds vertices, per-vertex unit normals and triangles wound counter-clockwise
seen from outside (OpenGL's front face), in metres. Each object of a scene (subject, confusor,
obstruction) is merged into ONE mesh, because Mesa's software renderer pays mostly per draw call,
not per triangle (~15 µs per geom per view, measured; see docs/BENCHMARKS.md): a 30-object scene
drawn as 30 meshes renders 180 views several times faster than the same scene as 90 primitives.

Conventions: every primitive is centred on the origin unless its docstring says otherwise; ``z``
is up. Rotations are 3×3 matrices from :func:`rot_x`, :func:`rot_y`, :func:`rot_z` (degrees).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Mesh:
    vertices: np.ndarray
    """float64 [n, 3] positions, metres."""
    normals: np.ndarray
    """float64 [n, 3] unit normals, one per vertex."""
    faces: np.ndarray
    """int32 [m, 3] vertex indices, counter-clockwise seen from outside."""

    def transformed(self, rotation: np.ndarray | None = None, translation=(0.0, 0.0, 0.0),
                    scale=(1.0, 1.0, 1.0)) -> "Mesh":
        """The mesh scaled per axis first, then rotated, then translated (normals follow)."""
        s = np.asarray(scale, dtype=float)
        if np.any(s <= 0) or not np.all(np.isfinite(s)):
            raise ValueError(f"mesh scale must be positive and finite, got {tuple(s)}")
        r = np.eye(3) if rotation is None else np.asarray(rotation, dtype=float)
        v = (self.vertices * s) @ r.T + np.asarray(translation, dtype=float)
        n = (self.normals / s) @ r.T
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        return Mesh(v, n, self.faces)


def merge(meshes: list[Mesh]) -> tuple[Mesh, np.ndarray]:
    """One mesh from several, and the index of the source mesh of every vertex."""
    if not meshes:
        raise ValueError("merge needs at least one mesh")
    offsets = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
    faces = np.concatenate([m.faces + o for m, o in zip(meshes, offsets)]).astype(np.int32)
    owner = np.concatenate([np.full(len(m.vertices), i) for i, m in enumerate(meshes)])
    mesh = Mesh(np.concatenate([m.vertices for m in meshes]),
                np.concatenate([m.normals for m in meshes]), faces)
    return mesh, owner


def rot_x(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=float)


def rot_y(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], dtype=float)


def rot_z(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], dtype=float)


def _flat(corners: np.ndarray, quads: list[tuple[int, ...]]) -> Mesh:
    """Flat-shaded mesh from corner points and CCW polygons (each fanned into triangles)."""
    verts, norms, faces = [], [], []
    for poly in quads:
        p = corners[list(poly)]
        n = np.cross(p[1] - p[0], p[2] - p[0])
        n /= np.linalg.norm(n)
        base = len(verts)
        verts.extend(p)
        norms.extend([n] * len(p))
        faces.extend((base, base + i, base + i + 1) for i in range(1, len(p) - 1))
    return Mesh(np.array(verts, float), np.array(norms, float), np.array(faces, np.int32))


def box(hx: float, hy: float, hz: float) -> Mesh:
    """A box with half sizes ``hx, hy, hz``."""
    c = np.array([[x, y, z] for z in (-hz, hz) for y in (-hy, hy) for x in (-hx, hx)], float)
    # corner index = x + 2y + 4z (0 = minus side)
    quads = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    return _flat(c, quads)


def prism(polygon_xy, z0: float, z1: float) -> Mesh:
    """A convex polygon (CCW in the xy plane) extruded from ``z0`` to ``z1`` (z1 > z0)."""
    p = np.asarray(polygon_xy, float)
    n = len(p)
    if n < 3 or not z1 > z0:
        raise ValueError("prism needs at least 3 points and z1 > z0")
    corners = np.concatenate([np.c_[p, np.full(n, z0)], np.c_[p, np.full(n, z1)]])
    polys = [tuple(range(n - 1, -1, -1)), tuple(range(n, 2 * n))]
    polys += [(i, (i + 1) % n, n + (i + 1) % n, n + i) for i in range(n)]
    return _flat(corners, polys)


def pyramid(hx: float, hy: float, height: float) -> Mesh:
    """A pyramid on a ``2hx × 2hy`` base at ``z = 0``, apex at ``z = height``."""
    c = np.array([[-hx, -hy, 0], [hx, -hy, 0], [hx, hy, 0], [-hx, hy, 0], [0, 0, height]], float)
    return _flat(c, [(3, 2, 1, 0), (0, 1, 4), (1, 2, 4), (2, 3, 4), (3, 0, 4)])


def _ring(radius: float, z: float, segments: int) -> np.ndarray:
    a = np.linspace(0.0, 2 * math.pi, segments, endpoint=False)
    return np.c_[radius * np.cos(a), radius * np.sin(a), np.full(segments, z)]


def _strip(top: int, bottom: int, segments: int) -> list[tuple[int, int, int]]:
    """Triangles joining ring ``bottom`` (lower) to ring ``top`` (upper), CCW from outside."""
    out = []
    for i in range(segments):
        i2 = (i + 1) % segments
        out += [(bottom + i, bottom + i2, top + i2), (bottom + i, top + i2, top + i)]
    return out


def _cap(centre_z: float, ring: np.ndarray, up: bool) -> Mesh:
    n = len(ring)
    v = np.vstack([[0.0, 0.0, centre_z], ring])
    nz = 1.0 if up else -1.0
    f = [(0, 1 + i, 1 + (i + 1) % n) if up else (0, 1 + (i + 1) % n, 1 + i) for i in range(n)]
    return Mesh(v, np.tile([0.0, 0.0, nz], (n + 1, 1)), np.array(f, np.int32))


def cylinder(radius: float, hz: float, segments: int = 12) -> Mesh:
    """A cylinder along ``z``, from ``-hz`` to ``hz``."""
    lo, hi = _ring(radius, -hz, segments), _ring(radius, hz, segments)
    side_n = np.vstack([lo, hi]) * [1, 1, 0] / radius
    side = Mesh(np.vstack([lo, hi]), side_n, np.array(_strip(segments, 0, segments), np.int32))
    return merge([side, _cap(hz, hi, True), _cap(-hz, lo, False)])[0]


def cone(radius: float, height: float, segments: int = 12) -> Mesh:
    """A cone on a disc at ``z = 0``, apex at ``z = height``."""
    base = _ring(radius, 0.0, segments)
    slope = np.c_[height * base[:, :2] / radius, np.full(segments, radius)]
    slope /= np.linalg.norm(slope, axis=1, keepdims=True)
    apex = np.tile([0.0, 0.0, height], (segments, 1))
    faces = [(i, (i + 1) % segments, segments + i) for i in range(segments)]
    side = Mesh(np.vstack([base, apex]), np.vstack([slope, slope]), np.array(faces, np.int32))
    return merge([side, _cap(0.0, base, False)])[0]


def _latlong(radii, latitudes_deg, z_shift, slices: int) -> Mesh:
    """Rings of an ellipsoid at the given latitudes (bottom to top), shifted by ``z_shift[i]``."""
    rx, ry, rz = radii
    verts, norms, faces = [], [], []
    lon = np.linspace(0.0, 2 * math.pi, slices, endpoint=False)
    for lat, dz in zip(np.radians(latitudes_deg), z_shift):
        unit = np.c_[np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.full(slices, np.sin(lat))]
        verts.append(unit * [rx, ry, rz] + [0.0, 0.0, dz])
        n = unit / [rx, ry, rz]
        norms.append(n / np.linalg.norm(n, axis=1, keepdims=True))
    for i in range(len(latitudes_deg) - 1):
        faces += _strip((i + 1) * slices, i * slices, slices)
    v = np.vstack(verts)
    f = np.array(faces, np.int32)
    area = np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    return Mesh(v, np.vstack(norms), f[area > 1e-12])


def ellipsoid(rx: float, ry: float, rz: float, slices: int = 12, stacks: int = 8) -> Mesh:
    """An ellipsoid with semi-axes ``rx, ry, rz``."""
    lats = np.linspace(-90.0, 90.0, stacks + 1)
    return _latlong((rx, ry, rz), lats, np.zeros(stacks + 1), slices)


def dome(rx: float, ry: float, rz: float, slices: int = 12, stacks: int = 5) -> Mesh:
    """The upper half of an ellipsoid standing on its flat base at ``z = 0``."""
    lats = np.linspace(0.0, 90.0, stacks + 1)
    shell = _latlong((rx, ry, rz), lats, np.zeros(stacks + 1), slices)
    return merge([shell, _cap(0.0, shell.vertices[:slices], False)])[0]


def capsule(radius: float, half_length: float, slices: int = 12, stacks: int = 8) -> Mesh:
    """A capsule along ``z``: a cylinder of half-length ``half_length`` with hemispherical ends."""
    half = stacks // 2
    lats = np.r_[np.linspace(-90.0, 0.0, half + 1), np.linspace(0.0, 90.0, half + 1)]
    shift = np.r_[np.full(half + 1, -half_length), np.full(half + 1, half_length)]
    return _latlong((radius, radius, radius), lats, shift, slices)
