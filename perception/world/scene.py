"""A scene: every parameter of one generated world, as frozen dataclasses (JSON round-trip).

Frame: ENU metres with the origin on the ground at the **aim point** (the disk centre, as in
``flight.geometry``). The aim point is the subject's position perturbed by the aim error, so the
subject stands at ``-aim_offset_m`` and is off-centre in the images by up to the aim error.
Every object stands on the ground (``z = 0``); ``yaw_deg`` is the compass heading of its front
(local ``+x``), clockwise from north.

Mask instance ids (``SceneRenderer``): 0 ground or sky, 1 the subject, 2.. the confusors, then the
obstructions in the order of ``Scene.obstructions`` (see :meth:`Scene.instance_ids`).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import lru_cache

from flight.geometry import DiskConfig
from perception.world import shapes

SCENE_VERSION = 1
KINDS = ("subject", "confusor", "obstruction")
GROUND_TEXTURES = ("checker", "gradient", "flat")
GROUND_MARKS = ("none", "edge", "random", "cross")


def _finite(name: str, *values: float) -> None:
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f"{name} must be a finite number, got {v!r}")


def _unit(name: str, *values: float) -> None:
    _finite(name, *values)
    for v in values:
        if not 0.0 <= v <= 1.0:
            raise ValueError(f"{name} must be in [0, 1], got {v!r}")


@lru_cache(maxsize=4096)
def _radius(type_name: str, size_m: tuple[float, float, float]) -> float:
    return shapes.footprint_radius_m(type_name, size_m)


@dataclass(frozen=True)
class SceneObject:
    """One subject, confusor or obstruction."""

    kind: str
    """"subject", "confusor" or "obstruction"."""
    type: str
    """One of ``shapes.SUBJECT_TYPES`` (subject, confusor) or ``shapes.OBSTRUCTION_TYPES``."""
    east_m: float
    north_m: float
    yaw_deg: float
    """Compass heading of the object's front, clockwise from north (paper: random rotation)."""
    size_m: tuple[float, float, float]
    """Length (along its front), width and height: the type's base size times the scale
    (subjects) or times a random stretch per axis (obstructions)."""
    hue: float
    """Hue in [0, 1) (paper: random hue / randomly assigned colour)."""
    saturation: float
    value: float

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"object kind must be one of {KINDS}, got {self.kind!r}")
        allowed = shapes.OBSTRUCTION_TYPES if self.kind == "obstruction" else shapes.SUBJECT_TYPES
        if self.type not in allowed:
            raise ValueError(f"a {self.kind} must be one of {allowed}, got {self.type!r}")
        _finite("object position/yaw", self.east_m, self.north_m, self.yaw_deg)
        size = tuple(self.size_m)
        if len(size) != 3:
            raise ValueError(f"object size_m must have 3 lengths, got {self.size_m!r}")
        _finite("object size_m", *size)
        if min(size) <= 0:
            raise ValueError(f"object size_m must be positive, got {self.size_m!r}")
        object.__setattr__(self, "size_m", tuple(float(x) for x in size))
        _unit("object hue/saturation/value", self.hue, self.saturation, self.value)

    @property
    def height_m(self) -> float:
        return self.size_m[2]

    @property
    def radius_m(self) -> float:
        """Radius of the circle around its position that holds its footprint."""
        return _radius(self.type, self.size_m)


@dataclass(frozen=True)
class Ground:
    """The ground: a MuJoCo built-in texture with random colours (paper: variety over realism)."""

    texture: str
    """"checker", "gradient" or "flat" (MuJoCo built-in 2D textures)."""
    mark: str
    """"none", "edge", "random" or "cross" (MuJoCo texture marks)."""
    rgb1: tuple[float, float, float]
    rgb2: tuple[float, float, float]
    markrgb: tuple[float, float, float]
    random_frac: float
    """Fraction of texels set to ``markrgb`` when ``mark == "random"``."""
    tile_m: float
    """Side of one texture repeat on the ground, metres."""
    texture_px: int
    """Side of the texture image, texels."""

    def __post_init__(self) -> None:
        if self.texture not in GROUND_TEXTURES or self.mark not in GROUND_MARKS:
            raise ValueError(f"ground texture/mark must be in {GROUND_TEXTURES}/{GROUND_MARKS}, "
                             f"got {self.texture!r}/{self.mark!r}")
        for name in ("rgb1", "rgb2", "markrgb"):
            rgb = tuple(getattr(self, name))
            if len(rgb) != 3:
                raise ValueError(f"ground {name} must have 3 components, got {rgb!r}")
            _unit(f"ground {name}", *rgb)
            object.__setattr__(self, name, tuple(float(x) for x in rgb))
        _unit("ground random_frac", self.random_frac)
        _finite("ground tile_m", self.tile_m)
        if self.tile_m <= 0 or not 8 <= int(self.texture_px) <= 1024:
            raise ValueError(f"ground tile_m must be > 0 and texture_px in 8..1024, got {self.tile_m}, {self.texture_px}")


@dataclass(frozen=True)
class Light:
    """One directional light (the sun) plus ambient light; shadows are off (speed)."""

    azimuth_deg: float
    """Compass bearing the light comes from."""
    elevation_deg: float
    """Elevation of the light above the horizon."""
    diffuse: float
    ambient: float
    specular: float

    def __post_init__(self) -> None:
        _finite("light azimuth/elevation", self.azimuth_deg, self.elevation_deg)
        if not 0.0 < self.elevation_deg <= 90.0:
            raise ValueError(f"light elevation_deg must be in (0, 90], got {self.elevation_deg}")
        _unit("light diffuse/ambient/specular", self.diffuse, self.ambient, self.specular)

    @property
    def direction(self) -> tuple[float, float, float]:
        """Unit ENU vector the light travels along (from the sky down to the ground)."""
        az, el = math.radians(self.azimuth_deg), math.radians(self.elevation_deg)
        return (-math.sin(az) * math.cos(el), -math.cos(az) * math.cos(el), -math.sin(el))


@dataclass(frozen=True)
class Scene:
    """Every parameter of one scene; ``generate_scene(seed)`` makes them, the renderer draws them."""

    seed: int
    disk: DiskConfig
    aim_offset_m: tuple[float, float]
    """Aim point minus subject position (east, north), metres; its length is at most the aim error."""
    subject: SceneObject
    confusors: tuple[SceneObject, ...]
    obstructions: tuple[SceneObject, ...]
    n_obs: int
    """Obstructions asked for; ``len(obstructions)`` were placed (fewer only if no room was found)."""
    ground: Ground
    light: Light
    ground_half_size_m: float = 300.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "confusors", tuple(self.confusors))
        object.__setattr__(self, "obstructions", tuple(self.obstructions))
        object.__setattr__(self, "aim_offset_m", tuple(float(x) for x in self.aim_offset_m))
        if self.subject.kind != "subject":
            raise ValueError("Scene.subject must be of kind 'subject'")
        if any(c.kind != "confusor" for c in self.confusors) or any(o.kind != "obstruction" for o in self.obstructions):
            raise ValueError("Scene.confusors / obstructions hold objects of the wrong kind")
        _finite("Scene.aim_offset_m", *self.aim_offset_m)
        if len(self.aim_offset_m) != 2:
            raise ValueError("Scene.aim_offset_m must be (east, north)")

    @property
    def objects(self) -> tuple[SceneObject, ...]:
        """Subject, confusors, obstructions: index + 1 is the object's mask instance id."""
        return (self.subject, *self.confusors, *self.obstructions)

    def instance_ids(self) -> dict[str, list[int]]:
        """Mask ids per kind: {"subject": [1], "confusor": [2, 3], "obstruction": [4, ...]}."""
        ids: dict[str, list[int]] = {k: [] for k in KINDS}
        for i, obj in enumerate(self.objects):
            ids[obj.kind].append(i + 1)
        return ids

    def to_json(self) -> dict:
        """Every parameter as a JSON-serialisable dict (``Scene.from_json`` reads it back)."""
        d = dataclasses.asdict(self)
        d["version"] = SCENE_VERSION
        return d

    @staticmethod
    def from_json(d: dict) -> "Scene":
        """A scene from ``to_json``'s dict; a malformed dict raises ValueError naming the problem."""
        try:
            if d.get("version") != SCENE_VERSION:
                raise ValueError(f"scene version {d.get('version')!r} is not {SCENE_VERSION}")
            seed = d["seed"]
            if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
                raise ValueError(f"scene seed must be a non-negative integer, got {seed!r}")

            def obj(o):
                return SceneObject(**{**o, "size_m": tuple(o["size_m"])})
            return Scene(
                seed=seed, disk=DiskConfig(**d["disk"]), aim_offset_m=tuple(d["aim_offset_m"]),
                subject=obj(d["subject"]), confusors=tuple(obj(o) for o in d["confusors"]),
                obstructions=tuple(obj(o) for o in d["obstructions"]), n_obs=int(d["n_obs"]),
                ground=Ground(**d["ground"]), light=Light(**d["light"]),
                ground_half_size_m=float(d["ground_half_size_m"]))
        except (KeyError, TypeError, AttributeError) as exc:
            raise ValueError(f"malformed scene JSON: {exc!r}") from exc
