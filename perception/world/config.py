"""Parameters of scene generation (one dataclass; paper §Simulation where the paper is exact).

Lengths are given for the paper's standoff ``d = 60 m`` and scaled by ``d / 60`` for other disks
(the paper: "for a standoff distance d = 60 (simulated) meters, we set the inner radius of the
placement region to 10m and the outer to 35m").
"""
from __future__ import annotations

from dataclasses import dataclass

REFERENCE_D_M = 60.0
"""The standoff the lengths below are given for; a disk with another ``d`` scales them by d/60."""


@dataclass(frozen=True)
class WorldConfig:
    aim_error_max_m: float = 5.0
    """Aim error: the orbit centre is perturbed by up to this distance from the subject, uniform
    over the disc (paper §Simulation: "up to 5m, conservative estimate of GPS accuracy")."""
    n_obs_range: tuple[int, int] = (20, 25)
    """n_obs, inclusive range drawn when ``generate_scene(n_obs=None)``. The paper gives only its
    evaluation range, 20..25 (§Experiments); we use it for every scene by default."""
    obs_annulus_m: tuple[float, float] = (10.0, 35.0)
    """Inner and outer radius (around the subject) of the region where obstruction and confusor
    centres are placed (paper §Simulation: 10 m and 35 m for d = 60 m)."""
    n_confusors: int = 2
    """Confusors: copies of the subject's type (paper §Simulation: two)."""
    confusor_min_hue_dist: float = 0.15
    """Smallest circular hue distance (hue in [0, 1)) between a confusor and the subject. The paper
    only says "a different hue"; 0.15 (54°) is our choice, enough to see the difference."""
    obs_max_height_frac: float = 0.9
    """Obstructions are at most this fraction of the disk height h. The paper: "the height does not
    exceed that of the flight disk"; the 10 % margin is ours, so no camera sits on a roof."""
    subject_scale_range: tuple[float, float] = (0.8, 1.25)
    """Uniform scale of the subject (and each confusor) relative to its type's base size (ours)."""
    obs_base_size_m: tuple[float, float] = (3.0, 8.0)
    """Range of an obstruction's base footprint side before stretching (ours)."""
    obs_stretch_range: tuple[float, float] = (0.6, 1.7)
    """Random stretch of an obstruction along its length and width (paper: "stretch"; range ours)."""
    overlap_gap_m: float = 0.5
    """Minimum gap between footprint circles that counts as not overlapping (ours)."""
    placement_tries: int = 200
    """Positions tried per obstruction or confusor before it is dropped (the paper: an overlapping
    obstruction "is not placed"); with the defaults every object finds a place."""
    subject_sv: tuple[tuple[float, float], tuple[float, float]] = ((0.5, 0.95), (0.55, 0.95))
    """Saturation and value ranges of subjects and confusors (their hue is uniform; ranges ours)."""
    obs_sv: tuple[tuple[float, float], tuple[float, float]] = ((0.2, 0.85), (0.35, 0.95))
    """Saturation and value ranges of obstructions (hue uniform, paper: "randomly assigned color")."""
    ground_half_size_m: float = 300.0
    """Half side of the square ground. At θ = 30° the top image edge meets the ground ~150 m from
    the outer orbit, so no disk view sees past it (ours)."""

    def __post_init__(self) -> None:
        lo, hi = self.n_obs_range
        if not (isinstance(lo, int) and isinstance(hi, int) and 0 <= lo <= hi <= MAX_N_OBS):
            raise ValueError(f"WorldConfig.n_obs_range must be integers 0 <= lo <= hi <= {MAX_N_OBS}, got {self.n_obs_range}")
        r_in, r_out = self.obs_annulus_m
        if not 0.0 <= r_in < r_out:
            raise ValueError(f"WorldConfig.obs_annulus_m must satisfy 0 <= inner < outer, got {self.obs_annulus_m}")
        if not 0.0 <= self.aim_error_max_m < r_in + 1e-9 or self.aim_error_max_m != self.aim_error_max_m:
            raise ValueError(f"WorldConfig.aim_error_max_m must be in [0, inner radius], got {self.aim_error_max_m}")
        if not 0.0 <= self.confusor_min_hue_dist <= 0.4:
            raise ValueError(f"WorldConfig.confusor_min_hue_dist must be in [0, 0.4], got {self.confusor_min_hue_dist}")
        if not 0.0 < self.obs_max_height_frac <= 1.0:
            raise ValueError(f"WorldConfig.obs_max_height_frac must be in (0, 1], got {self.obs_max_height_frac}")
        if self.n_confusors < 0 or self.placement_tries < 1:
            raise ValueError("WorldConfig.n_confusors must be >= 0 and placement_tries >= 1")
        for name in ("subject_scale_range", "obs_base_size_m", "obs_stretch_range"):
            a, b = getattr(self, name)
            if not 0.0 < a <= b:
                raise ValueError(f"WorldConfig.{name} must satisfy 0 < low <= high, got {(a, b)}")


MAX_N_OBS = 200
"""Largest n_obs accepted (the annulus holds far fewer without overlaps)."""

DEFAULT_WORLD = WorldConfig()
