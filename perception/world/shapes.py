"""The 7 subject types and 8 obstruction types, each built from primitives (paper §Simulation).

Every type has a *base recipe*: a list of ``(mesh, slot)`` parts in the object's local frame
(``x`` forward, ``y`` left, ``z`` up, metres), re-centred so that its footprint's bounding box is
centred on the origin and it stands on ``z = 0``. An object of a scene is its type's base mesh
scaled per axis to the object's ``size_m`` (length along x, width along y, height): subjects and
confusors are scaled uniformly (so they keep their proportions), obstructions are stretched.

Slots name a part's colour role; the object's own colour (random hue) is slot ``MAIN``, the
others are derived from it or fixed (see :func:`slot_colours`). Train and ship are long and
asymmetric (a locomotive with a chimney at one end, a bow at one end and the bridge at the
other), so they look different from every side, as the paper asks.
"""
from __future__ import annotations

import colorsys
from functools import lru_cache

import numpy as np

from perception.world import primitives as P
from perception.world.primitives import Mesh

SUBJECT_TYPES = ("cube", "train", "plane", "ship", "sphere", "car", "capsule")
"""The paper's 7 subjects, in the order of its Figure (cube, train, plane, ship, sphere, car, capsule)."""
OBSTRUCTION_TYPES = ("block", "tower", "dome", "pyramid", "wall", "tree", "house", "arch")
"""Our 8 obstruction types (the paper has 8 but does not name them)."""

MAIN, SECOND, DARK, LIGHT, GLASS, WOOD, ACCENT = range(7)
N_SLOTS = 7


def slot_colours(hue: float, saturation: float, value: float) -> np.ndarray:
    """RGB in [0, 1] for every slot of an object with the given HSV colour, shape [N_SLOTS, 3]."""
    def hsv(h, s, v):
        return colorsys.hsv_to_rgb(h % 1.0, min(max(s, 0.0), 1.0), min(max(v, 0.0), 1.0))
    return np.array([
        hsv(hue, saturation, value),                 # MAIN: the object's colour
        hsv(hue, saturation * 0.8, value * 0.6),     # SECOND: a darker shade of it
        (0.09, 0.09, 0.10),                          # DARK: wheels, chassis, chimney
        (0.88, 0.88, 0.85),                          # LIGHT: superstructure, lamps
        (0.12, 0.16, 0.22),                          # GLASS: windows
        (0.36, 0.25, 0.15),                          # WOOD: tree trunks
        hsv(hue + 0.5, saturation, value),           # ACCENT: the complementary hue
    ])


Part = tuple[Mesh, int]


def _at(mesh: Mesh, x=0.0, y=0.0, z=0.0, rotation=None) -> Mesh:
    return mesh.transformed(rotation=rotation, translation=(x, y, z))


ALONG_X = P.rot_y(90.0)   # turns a z-axis cylinder/capsule to lie along x
ALONG_Y = P.rot_x(90.0)   # ... along y (wheels)
# extrusion axis z -> x, polygon (a, b) -> (y, z): for roofs and fins drawn in a cross-section
SECTION_YZ = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def _wheels(xs, y: float, radius: float, half_width: float) -> list[Part]:
    wheel = P.cylinder(radius, half_width, 10)
    return [(_at(wheel, x, s * y, radius, ALONG_Y), DARK) for x in xs for s in (-1.0, 1.0)]


# ---- subjects (base sizes in metres, before the scene's random scale) ----

def _cube() -> list[Part]:
    return [(_at(P.box(3.0, 3.0, 3.0), z=3.0), MAIN)]


def _sphere() -> list[Part]:
    return [(_at(P.ellipsoid(3.5, 3.5, 3.5, 16, 10), z=3.5), MAIN)]


def _capsule() -> list[Part]:
    return [(_at(P.capsule(2.0, 2.5, 14, 10), z=4.5), MAIN)]


def _car() -> list[Part]:
    parts = [
        (_at(P.box(4.5, 1.9, 0.7), z=1.5), MAIN),                       # body
        (_at(P.box(2.3, 1.75, 0.75), -0.6, 0.0, 2.95), GLASS),          # cabin
        (_at(P.box(2.1, 1.8, 0.08), -0.6, 0.0, 3.75), MAIN),            # roof
        (_at(P.box(0.06, 0.4, 0.2), 4.5, 1.25, 1.75), LIGHT),           # headlamps
        (_at(P.box(0.06, 0.4, 0.2), 4.5, -1.25, 1.75), LIGHT),
        (_at(P.box(0.06, 1.5, 0.15), -4.5, 0.0, 1.8), ACCENT),          # tail lamps
    ]
    return parts + _wheels((-2.9, 2.9), 1.85, 0.8, 0.35)


def _plane() -> list[Part]:
    fuselage = P.capsule(1.1, 6.0, 12, 8)
    engine = P.cylinder(0.55, 1.2, 10)
    fin = P.prism([(-1.4, 0.0), (0.6, 0.0), (-0.6, 2.6)], -0.1, 0.1)   # drawn in (x, z)
    fin_r = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # (a, b, c) -> (x, -c, b)
    return [
        (_at(fuselage, z=2.8, rotation=ALONG_X), MAIN),
        (_at(P.box(1.5, 8.0, 0.15), 0.8, 0.0, 2.5), SECOND),            # wings
        (_at(P.box(0.8, 3.0, 0.12), -6.2, 0.0, 3.0), SECOND),           # tailplane
        (_at(fin, -6.0, 0.0, 3.3, rotation=fin_r), MAIN),               # fin
        (_at(P.box(0.7, 0.8, 0.3), 5.4, 0.0, 3.6), GLASS),              # cockpit
        (_at(engine, 1.4, 3.8, 1.8, ALONG_X), DARK),
        (_at(engine, 1.4, -3.8, 1.8, ALONG_X), DARK),
        (_at(P.box(0.12, 0.12, 0.9), 5.0, 0.0, 0.9), DARK),              # landing gear
        (_at(P.box(0.12, 0.12, 0.9), 0.0, 1.5, 0.9), DARK),
        (_at(P.box(0.12, 0.12, 0.9), 0.0, -1.5, 0.9), DARK),
    ]


def _train() -> list[Part]:
    parts = [
        (_at(P.box(4.2, 1.5, 0.35), 8.3, 0.0, 1.0), DARK),              # locomotive chassis
        (_at(P.cylinder(1.15, 2.6, 12), 9.6, 0.0, 2.5, ALONG_X), MAIN),  # boiler
        (_at(P.box(1.5, 1.5, 1.6), 5.6, 0.0, 2.95), SECOND),            # cab
        (_at(P.box(1.7, 1.65, 0.1), 5.6, 0.0, 4.6), DARK),              # cab roof
        (_at(P.cylinder(0.4, 0.7, 8), 11.4, 0.0, 4.0), DARK),           # chimney
        (_at(P.box(0.2, 1.5, 0.35), 12.5, 0.0, 1.0), ACCENT),           # buffer beam
    ]
    parts += _wheels((7.0, 9.0, 11.0), 1.45, 0.65, 0.2)
    for i, cx in enumerate((-0.5, -9.5)):
        parts += [
            (_at(P.box(4.2, 1.5, 1.5), cx, 0.0, 2.4), MAIN if i == 0 else SECOND),  # carriage
            (_at(P.box(3.8, 1.53, 0.35), cx, 0.0, 2.9), GLASS),                     # windows
            (_at(P.box(4.3, 1.3, 0.15), cx, 0.0, 4.0), SECOND),                     # roof
        ]
        parts += _wheels((cx - 3.0, cx + 3.0), 1.45, 0.6, 0.2)
    return parts


def _ship() -> list[Part]:
    return [
        (_at(P.box(7.5, 2.6, 1.1), -1.0, 0.0, 1.1), MAIN),              # hull
        (P.prism([(6.5, -2.6), (11.0, 0.0), (6.5, 2.6)], 0.0, 2.2), MAIN),  # bow
        (_at(P.box(2.0, 2.1, 1.3), -6.0, 0.0, 3.5), LIGHT),             # superstructure
        (_at(P.box(1.4, 2.3, 0.6), -6.0, 0.0, 5.4), LIGHT),             # bridge
        (_at(P.box(1.42, 2.32, 0.2), -6.0, 0.0, 5.5), GLASS),           # bridge windows
        (_at(P.cylinder(0.75, 1.3, 10), -3.6, 0.0, 4.8), SECOND),       # funnel
        (_at(P.cylinder(0.15, 2.5, 6), 3.5, 0.0, 4.7), DARK),           # mast
        (_at(P.box(1.2, 1.1, 0.55), 0.0, 1.15, 2.75), ACCENT),          # containers
        (_at(P.box(1.2, 1.1, 0.55), 0.0, -1.15, 2.75), SECOND),
        (_at(P.box(1.2, 1.1, 0.55), 2.6, 1.15, 2.75), SECOND),
        (_at(P.box(1.2, 1.1, 0.55), 2.6, -1.15, 2.75), ACCENT),
    ]


# ---- obstructions (unit-ish base shapes; the scene stretches them to their size) ----

def _block() -> list[Part]:
    return [(_at(P.box(0.5, 0.5, 0.47), z=0.47), MAIN), (_at(P.box(0.45, 0.45, 0.03), z=0.97), SECOND)]


def _tower() -> list[Part]:
    return [(_at(P.cylinder(0.5, 0.42, 12), z=0.42), MAIN), (_at(P.cone(0.52, 0.16, 12), z=0.84), SECOND)]


def _dome() -> list[Part]:
    return [(P.dome(0.5, 0.5, 1.0, 14, 5), MAIN)]


def _pyramid() -> list[Part]:
    return [(P.pyramid(0.5, 0.5, 1.0), MAIN)]


def _wall() -> list[Part]:
    return [(_at(P.box(0.5, 0.5, 0.45), z=0.45), MAIN), (_at(P.box(0.5, 0.55, 0.05), z=0.95), SECOND)]


def _tree() -> list[Part]:
    return [(_at(P.cylinder(0.08, 0.2, 8), z=0.2), WOOD), (_at(P.ellipsoid(0.5, 0.5, 0.36, 12, 7), z=0.64), MAIN)]


def _house() -> list[Part]:
    roof = P.prism([(-0.5, 0.0), (0.5, 0.0), (0.0, 0.4)], -0.5, 0.5)
    return [(_at(P.box(0.46, 0.46, 0.3), z=0.3), MAIN), (_at(roof, z=0.6, rotation=SECTION_YZ), SECOND)]


def _arch() -> list[Part]:
    pillar = P.box(0.5, 0.14, 0.42)
    return [(_at(pillar, 0.0, 0.36, 0.42), MAIN), (_at(pillar, 0.0, -0.36, 0.42), MAIN),
            (_at(P.box(0.5, 0.5, 0.08), z=0.92), SECOND)]


RECIPES = {
    "cube": _cube, "train": _train, "plane": _plane, "ship": _ship, "sphere": _sphere,
    "car": _car, "capsule": _capsule,
    "block": _block, "tower": _tower, "dome": _dome, "pyramid": _pyramid, "wall": _wall,
    "tree": _tree, "house": _house, "arch": _arch,
}


@lru_cache(maxsize=None)
def base_mesh(type_name: str) -> tuple[Mesh, np.ndarray, np.ndarray]:
    """A type's merged base mesh (centred, on the ground), its vertex slots, and its size (L, W, H)."""
    if type_name not in RECIPES:
        raise ValueError(f"unknown object type {type_name!r}; known: {', '.join(RECIPES)}")
    parts = RECIPES[type_name]()
    mesh, owner = P.merge([m for m, _ in parts])
    slots = np.array([s for _, s in parts])[owner]
    lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    centre = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
    mesh = Mesh(mesh.vertices - centre, mesh.normals, mesh.faces)
    for a in (mesh.vertices, mesh.normals, slots):
        a.setflags(write=False)
    return mesh, slots, hi - lo


def base_size_m(type_name: str) -> tuple[float, float, float]:
    """Length (x), width (y) and height of a type's base shape, metres."""
    return tuple(float(x) for x in base_mesh(type_name)[2])


def object_mesh(type_name: str, size_m) -> tuple[Mesh, np.ndarray]:
    """The type's mesh scaled to ``size_m`` = (length, width, height), in the object's frame."""
    mesh, slots, base = base_mesh(type_name)
    size = np.asarray(size_m, dtype=float)
    if size.shape != (3,) or np.any(~np.isfinite(size)) or np.any(size <= 0):
        raise ValueError(f"object size must be three positive lengths, got {size_m!r}")
    return mesh.transformed(scale=size / base), slots


def footprint_radius_m(type_name: str, size_m) -> float:
    """Radius of the smallest origin-centred circle that holds the object's footprint."""
    mesh, _ = object_mesh(type_name, size_m)
    return float(np.max(np.hypot(mesh.vertices[:, 0], mesh.vertices[:, 1])))
