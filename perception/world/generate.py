"""One seed -> one scene, following the paper's §Simulation (see ``config.WorldConfig``).

Order of construction, each aspect from its own child of the seed (``numpy.random.SeedSequence``),
so that asking for a different ``n_obs`` changes the obstructions only:

1. the subject: one of the 7 types, random scale, heading and colour, standing at ``-aim_offset``;
2. the aim error: a point uniform in the disc of radius ``aim_error_max_m`` (the disk centre);
3. the confusors: the subject's type, placed like obstructions, hue at least
   ``confusor_min_hue_dist`` from the subject's, not overlapping the subject or each other;
4. ``n_obs`` obstructions of the 8 types: random colour, heading and stretch, height at most
   ``obs_max_height_frac · h``, centres in the annulus around the subject, footprints not
   overlapping the subject or a confusor (re-drawn up to ``placement_tries`` times, else dropped,
   as the paper drops them); obstructions may touch each other;
5. ground texture and colours, and the light.
"""
from __future__ import annotations

import colorsys
import dataclasses
import math

import numpy as np

from flight.geometry import DEFAULT_DISK, DiskConfig
from perception.world import shapes
from perception.world.config import DEFAULT_WORLD, MAX_N_OBS, REFERENCE_D_M, WorldConfig
from perception.world.scene import GROUND_MARKS, GROUND_TEXTURES, Ground, Light, Scene, SceneObject

_ASPECTS = ("subject", "aim", "confusors", "obstructions", "ground", "light", "n_obs")


def hue_distance(a: float, b: float) -> float:
    """Circular distance between two hues in [0, 1) (0.5 at most)."""
    d = abs(a - b) % 1.0
    return min(d, 1.0 - d)


def _check_seed(seed) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ValueError(f"scene seed must be an integer, got {seed!r}")
    if seed < 0:
        raise ValueError(f"scene seed must be non-negative, got {seed}")
    return int(seed)


def _subject_like(kind: str, type_name: str, rng: np.random.Generator, cfg: WorldConfig,
                  scale: float, hue: float) -> SceneObject:
    (s_lo, s_hi), (v_lo, v_hi) = cfg.subject_sv
    size = np.array(shapes.base_size_m(type_name)) * rng.uniform(*cfg.subject_scale_range) * scale
    return SceneObject(kind=kind, type=type_name, east_m=0.0, north_m=0.0,
                       yaw_deg=float(rng.uniform(0.0, 360.0)), size_m=tuple(size), hue=hue,
                       saturation=float(rng.uniform(s_lo, s_hi)), value=float(rng.uniform(v_lo, v_hi)))


def _obstruction(rng: np.random.Generator, cfg: WorldConfig, scale: float, max_height_m: float) -> SceneObject:
    type_name = shapes.OBSTRUCTION_TYPES[int(rng.integers(len(shapes.OBSTRUCTION_TYPES)))]
    side = rng.uniform(*cfg.obs_base_size_m) * scale
    length, width = side * rng.uniform(*cfg.obs_stretch_range, size=2)
    height = {
        "block": (3.0, 20.0), "tower": (8.0, 27.0), "dome": (2.0, 8.0), "pyramid": (3.0, 14.0),
        "wall": (2.0, 8.0), "tree": (5.0, 15.0), "house": (4.0, 10.0), "arch": (5.0, 12.0),
    }[type_name]
    h = min(rng.uniform(*height) * scale, max_height_m)
    if type_name == "wall":      # long and thin
        length, width = length * 2.5, max(0.5 * scale, width * 0.15)
    if type_name == "tower":     # slender
        length, width = length * 0.6, width * 0.6
    (s_lo, s_hi), (v_lo, v_hi) = cfg.obs_sv
    return SceneObject(kind="obstruction", type=type_name, east_m=0.0, north_m=0.0,
                       yaw_deg=float(rng.uniform(0.0, 360.0)), size_m=(float(length), float(width), float(h)),
                       hue=float(rng.uniform(0.0, 1.0)), saturation=float(rng.uniform(s_lo, s_hi)),
                       value=float(rng.uniform(v_lo, v_hi)))


def _place(obj: SceneObject, rng: np.random.Generator, centre: np.ndarray, annulus: tuple[float, float],
           keep_clear: list[SceneObject], gap_m: float, tries: int) -> SceneObject | None:
    """``obj`` moved to a random point of the annulus whose footprint clears ``keep_clear``."""
    r_in, r_out = annulus
    for _ in range(tries):
        r = math.sqrt(rng.uniform(r_in ** 2, r_out ** 2))       # uniform over the annulus' area
        bearing = rng.uniform(0.0, 2.0 * math.pi)
        e, n = centre[0] + r * math.sin(bearing), centre[1] + r * math.cos(bearing)
        if all(math.hypot(e - o.east_m, n - o.north_m) >= obj.radius_m + o.radius_m + gap_m for o in keep_clear):
            return dataclasses.replace(obj, east_m=float(e), north_m=float(n))
    return None


def _ground(rng: np.random.Generator, scale: float) -> Ground:
    texture = GROUND_TEXTURES[int(rng.integers(len(GROUND_TEXTURES)))]
    mark = GROUND_MARKS[int(rng.integers(len(GROUND_MARKS)))]
    hue, sat, val = rng.uniform(0, 1), rng.uniform(0.05, 0.6), rng.uniform(0.25, 0.7)
    rgb1 = colorsys.hsv_to_rgb(hue, sat, val)
    rgb2 = colorsys.hsv_to_rgb((hue + rng.uniform(-0.08, 0.08)) % 1.0, sat * rng.uniform(0.6, 1.0),
                               val * rng.uniform(0.7, 1.0))
    markrgb = colorsys.hsv_to_rgb(rng.uniform(0, 1), rng.uniform(0, 0.5), rng.uniform(0.2, 0.8))
    return Ground(texture=texture, mark=mark, rgb1=tuple(rgb1), rgb2=tuple(rgb2), markrgb=tuple(markrgb),
                  random_frac=float(rng.uniform(0.01, 0.1)), tile_m=float(rng.uniform(4.0, 30.0) * scale),
                  texture_px=int(rng.choice([32, 64, 128])))


def _light(rng: np.random.Generator) -> Light:
    return Light(azimuth_deg=float(rng.uniform(0.0, 360.0)), elevation_deg=float(rng.uniform(25.0, 90.0)),
                 diffuse=float(rng.uniform(0.45, 0.85)), ambient=float(rng.uniform(0.2, 0.45)),
                 specular=float(rng.uniform(0.0, 0.15)))


def generate_scene(seed: int, n_obs: int | None = None, disk: DiskConfig = DEFAULT_DISK,
                   config: WorldConfig = DEFAULT_WORLD) -> Scene:
    """The scene of ``seed`` (the same seed always gives the same scene).

    ``n_obs`` is the number of obstructions (default: drawn from ``config.n_obs_range``). A
    negative or non-integer seed, or an ``n_obs`` outside 0..MAX_N_OBS, raises ValueError.
    """
    seed = _check_seed(seed)
    if n_obs is not None and (isinstance(n_obs, bool) or not isinstance(n_obs, (int, np.integer))
                              or not 0 <= n_obs <= MAX_N_OBS):
        raise ValueError(f"n_obs must be an integer in 0..{MAX_N_OBS} or None, got {n_obs!r}")
    rngs = dict(zip(_ASPECTS, (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(len(_ASPECTS)))))
    scale = disk.d_m / REFERENCE_D_M
    drawn_n_obs = int(rngs["n_obs"].integers(config.n_obs_range[0], config.n_obs_range[1] + 1))
    n_obs = drawn_n_obs if n_obs is None else int(n_obs)

    r = rngs["subject"]
    subject_type = shapes.SUBJECT_TYPES[int(r.integers(len(shapes.SUBJECT_TYPES)))]
    subject = _subject_like("subject", subject_type, r, config, scale, float(r.uniform(0.0, 1.0)))

    r = rngs["aim"]
    rho, phi = config.aim_error_max_m * scale * math.sqrt(r.uniform()), r.uniform(0.0, 2.0 * math.pi)
    aim = (rho * math.sin(phi), rho * math.cos(phi))
    subject = dataclasses.replace(subject, east_m=-aim[0], north_m=-aim[1])
    centre = np.array([subject.east_m, subject.north_m])
    annulus = (config.obs_annulus_m[0] * scale, config.obs_annulus_m[1] * scale)
    gap = config.overlap_gap_m * scale

    r = rngs["confusors"]
    confusors: list[SceneObject] = []
    for _ in range(config.n_confusors):
        d_min = config.confusor_min_hue_dist
        hue = (subject.hue + d_min + r.uniform(0.0, 1.0 - 2.0 * d_min)) % 1.0
        c = _place(_subject_like("confusor", subject_type, r, config, scale, hue), r, centre, annulus,
                   [subject, *confusors], gap, config.placement_tries)
        if c is not None:
            confusors.append(c)

    r = rngs["obstructions"]
    max_h = config.obs_max_height_frac * disk.h_m
    obstructions = []
    for _ in range(n_obs):
        o = _place(_obstruction(r, config, scale, max_h), r, centre, annulus, [subject, *confusors],
                   gap, config.placement_tries)
        if o is not None:
            obstructions.append(o)

    return Scene(seed=seed, disk=disk, aim_offset_m=aim, subject=subject, confusors=tuple(confusors),
                 obstructions=tuple(obstructions), n_obs=n_obs, ground=_ground(rngs["ground"], scale),
                 light=_light(rngs["light"]), ground_half_size_m=config.ground_half_size_m * scale)
