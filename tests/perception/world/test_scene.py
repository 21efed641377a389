"""Scene generation: determinism, the paper's placement rules over many seeds, JSON, bad input.

These tests check generated parameters (and the objects' actual meshes), not renders, so they
are fast; rendering is in test_render.py.
"""
import dataclasses
import json
import math

import numpy as np
import pytest

from flight.geometry import DEFAULT_DISK, DiskConfig
from perception.world import (DEFAULT_WORLD, OBSTRUCTION_TYPES, SUBJECT_TYPES, Scene, WorldConfig,
                              generate_scene, hue_distance, seeds)
from perception.world.mjcf import world_mesh

N_SEEDS = 150


@pytest.fixture(scope="module")
def scenes():
    return [generate_scene(s) for s in range(N_SEEDS)]


def test_same_seed_same_scene_and_different_seed_different_scene():
    a, b = generate_scene(42), generate_scene(42)
    assert a == b and a.to_json() == b.to_json()
    c = generate_scene(43)
    assert c != a
    assert (c.subject.type, c.subject.hue) != (a.subject.type, a.subject.hue)


def test_n_obs_changes_only_the_obstructions():
    a, b = generate_scene(7), generate_scene(7, n_obs=3)
    assert len(b.obstructions) == 3 and b.n_obs == 3
    assert (a.subject, a.confusors, a.ground, a.light, a.aim_offset_m) == \
        (b.subject, b.confusors, b.ground, b.light, b.aim_offset_m)


def test_subject_sits_at_minus_the_aim_offset_within_the_aim_error(scenes):
    for s in scenes:
        e, n = s.aim_offset_m
        assert math.hypot(e, n) <= DEFAULT_WORLD.aim_error_max_m + 1e-9
        assert (s.subject.east_m, s.subject.north_m) == pytest.approx((-e, -n))
    offsets = np.array([math.hypot(*s.aim_offset_m) for s in scenes])
    assert offsets.max() > 4.0 and offsets.min() < 1.5     # the whole disc is used


def test_placement_rules_hold_over_many_seeds(scenes):
    r_in, r_out = DEFAULT_WORLD.obs_annulus_m
    max_h = DEFAULT_WORLD.obs_max_height_frac * DEFAULT_DISK.h_m
    for s in scenes:
        subj = s.subject
        lo, hi = DEFAULT_WORLD.n_obs_range
        assert lo <= s.n_obs <= hi and len(s.obstructions) == s.n_obs
        assert len(s.confusors) == 2
        for o in (*s.confusors, *s.obstructions):
            dist = math.hypot(o.east_m - subj.east_m, o.north_m - subj.north_m)
            assert r_in <= dist <= r_out, (s.seed, o)
            assert dist >= o.radius_m + subj.radius_m, (s.seed, o)          # never overlaps the subject
            assert o.height_m <= max_h <= DEFAULT_DISK.h_m
        for o in s.obstructions:                                             # nor a confusor
            for c in s.confusors:
                assert math.hypot(o.east_m - c.east_m, o.north_m - c.north_m) >= o.radius_m + c.radius_m
        for c in s.confusors:
            assert c.type == subj.type
            assert hue_distance(c.hue, subj.hue) >= DEFAULT_WORLD.confusor_min_hue_dist - 1e-12


def test_footprint_radius_and_height_hold_the_real_meshes(scenes):
    for s in scenes[:40]:
        for o in s.objects:
            mesh, _ = world_mesh(o)
            v = mesh.vertices
            assert np.hypot(v[:, 0] - o.east_m, v[:, 1] - o.north_m).max() <= o.radius_m + 1e-6
            assert v[:, 2].min() >= -1e-9 and v[:, 2].max() == pytest.approx(o.height_m)


def test_every_subject_and_obstruction_type_occurs(scenes):
    assert {s.subject.type for s in scenes} == set(SUBJECT_TYPES)
    assert {o.type for s in scenes for o in s.obstructions} == set(OBSTRUCTION_TYPES)
    assert len(SUBJECT_TYPES) == 7 and len(OBSTRUCTION_TYPES) == 8


def test_scenes_vary_in_colour_ground_and_light(scenes):
    assert len({s.ground.texture for s in scenes}) == 3 and len({s.ground.mark for s in scenes}) == 4
    ground_hue = np.array([s.ground.rgb1 for s in scenes])
    assert ground_hue.std(axis=0).min() > 0.05
    assert np.ptp([s.light.elevation_deg for s in scenes]) > 40
    assert np.ptp([s.subject.hue for s in scenes]) > 0.9
    assert len({round(o.yaw_deg) for s in scenes for o in s.obstructions}) > 300      # random rotation
    stretch = [o.size_m[0] / o.size_m[1] for s in scenes for o in s.obstructions if o.type == "block"]
    assert min(stretch) < 0.6 and max(stretch) > 1.6                               # random stretch


def test_lengths_scale_with_the_standoff():
    disk = DiskConfig(d_m=120.0)
    s = generate_scene(5, disk=disk)
    assert s.disk == disk
    for o in (*s.confusors, *s.obstructions):
        dist = math.hypot(o.east_m - s.subject.east_m, o.north_m - s.subject.north_m)
        assert 20.0 <= dist <= 70.0
        assert o.height_m <= 0.9 * disk.h_m
    assert s.subject.size_m == pytest.approx(tuple(2 * x for x in generate_scene(5).subject.size_m))


def test_json_round_trip():
    s = generate_scene(11)
    back = Scene.from_json(json.loads(json.dumps(s.to_json())))
    assert back == s


@pytest.mark.parametrize("seed", [-1, -100, 1.5, "3", True, None])
def test_bad_seed_is_refused(seed):
    with pytest.raises(ValueError, match="seed"):
        generate_scene(seed)


@pytest.mark.parametrize("n_obs", [-1, 201, 2.0, True])
def test_bad_n_obs_is_refused(n_obs):
    with pytest.raises(ValueError, match="n_obs"):
        generate_scene(1, n_obs=n_obs)


@pytest.mark.parametrize("change", [
    {"n_obs_range": (5, 2)}, {"obs_annulus_m": (30.0, 10.0)}, {"aim_error_max_m": float("nan")},
    {"confusor_min_hue_dist": 0.6}, {"obs_max_height_frac": 1.5}, {"subject_scale_range": (0.0, 1.0)},
])
def test_bad_world_config_is_refused(change):
    with pytest.raises(ValueError, match="WorldConfig"):
        dataclasses.replace(WorldConfig(), **change)


def test_malformed_scene_json_is_refused():
    good = generate_scene(2).to_json()
    bad = [
        {**good, "version": 99},
        {k: v for k, v in good.items() if k != "subject"},
        {**good, "seed": -4},
        {**good, "subject": {**good["subject"], "type": "zeppelin"}},
        {**good, "subject": {**good["subject"], "hue": float("nan")}},
        {**good, "ground": {**good["ground"], "texture": "marble"}},
        {**good, "light": {**good["light"], "elevation_deg": -10.0}},
        {**good, "obstructions": [{**good["obstructions"][0], "size_m": [1.0, -2.0, 3.0]}]},
    ]
    for d in bad:
        with pytest.raises(ValueError):
            Scene.from_json(d)


def test_seed_splits_are_disjoint_and_the_demo_seed_is_outside_them():
    ranges = list(seeds.SPLITS.values())
    for i, a in enumerate(ranges):
        for b in ranges[i + 1:]:
            assert a.stop <= b.start or b.stop <= a.start
    assert seeds.split_of(seeds.DEMO_SEED) == "demo"
    assert all(seeds.DEMO_SEED not in r for r in ranges)
    assert list(seeds.PAPER_EVAL_SEEDS) == list(range(50))
    assert seeds.split_of(5) == "eval" and seeds.split_of(1_500_000) == "train"
    assert seeds.split_of(2_000_000) == "pretrain" and seeds.split_of(50_000) == "val"
