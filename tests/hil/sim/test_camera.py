"""The SITL camera as a function of a vehicle state (real MuJoCo renders, no threads, no Zenoh).

The key check: with the vehicle at a grid point, the trainee's view of the camera frame is the
environment's direct 84 × 84 render of that view, and the truth box is the direct render's box.
"""
import dataclasses
import math
import types

import numpy as np
import pytest

from flight.geometry import DEFAULT_DISK, GeoOrigin, grid_pose, grid_to_enu, snap_to_grid
from hil.link.frame import decode_frame, encode_frame
from hil.link.payloads import decode_truth, encode_truth
from hil.sim.camera import CameraConfig, SitlCamera, decode_jpeg, frame_truth, orientation_wxyz
from hil.sim.placement import DiskPlacement, default_disk_origin
from perception.frames import FrameGeometry
from perception.world import SceneRenderer, generate_scene
from perception.world.camera import camera_axes

SEED = 10_001                                   # a validation seed, never an evaluation one
HOME = (47.397742, 8.545594, 488.0)             # PX4's SITL home, the vehicle's default
GRID = [(5, 0), (5, 17), (3, 8), (0, 23)]


@pytest.fixture(scope="module")
def rig():
    scene = generate_scene(SEED)
    placement = DiskPlacement.default(*HOME, scene.disk)
    with SceneRenderer(sizes=(84,)) as renderer:
        views = renderer.render_disk(scene)[84]
        yield types.SimpleNamespace(scene=scene, placement=placement, views=views,
                                    camera=SitlCamera(scene, placement, renderer))


def state_at(placement, enu, t_s=12.5):
    north, east, up = placement.home_relative_m(enu)
    return types.SimpleNamespace(t_s=t_s, north_m=north, east_m=east, up_m=up)


def test_default_placement_puts_home_at_the_papers_start_point():
    lat, lon, alt = default_disk_origin(*HOME)
    assert lat < HOME[0] and lon == pytest.approx(HOME[1], abs=1e-9) and alt == HOME[2]
    p = DiskPlacement.default(*HOME)
    assert p.origin == GeoOrigin(lat, lon, alt)
    assert np.allclose(p.home_enu_m, [0.0, DEFAULT_DISK.r_max_m, 0.0], atol=1e-6)
    assert snap_to_grid(DEFAULT_DISK, *p.home_enu_m[:2]) == (DEFAULT_DISK.n_orbits - 1, 0)
    enu = np.array(grid_to_enu(DEFAULT_DISK, 2, 7))
    assert np.allclose(p.disk_enu_m(*p.home_relative_m(enu)), enu)
    # straight up from home is the outer orbit's alpha = 0 at the disk's height
    assert np.allclose(p.disk_enu_m(0.0, 0.0, DEFAULT_DISK.h_m), grid_to_enu(DEFAULT_DISK, 5, 0), atol=1e-6)
    higher = DiskPlacement(GeoOrigin(lat, lon, alt - 2.0), GeoOrigin(*HOME))     # ground 2 m below home
    assert higher.disk_enu_m(0.0, 0.0, 1.0)[2] == pytest.approx(3.0)
    with pytest.raises(ValueError, match="home_lat_deg"):
        default_disk_origin(float("nan"), 8.0, 0.0)


def test_camera_config_defaults_and_bad_values():
    cfg = CameraConfig()
    assert (cfg.width_px, cfg.height_px, cfg.rate_hz, cfg.max_wall_hz) == (748, 420, 10.0, 8.0)
    assert (cfg.jpeg_quality, cfg.jpeg_chroma, cfg.match_view_texture) == (95, "444", True)
    assert cfg.texture_lod_bias == pytest.approx(math.log2(5))
    assert dataclasses.replace(cfg, match_view_texture=False).texture_lod_bias == 0.0
    assert cfg.geometry == FrameGeometry(748, 420, 84) and cfg.geometry.decimation == 5
    # at speed K the wall rate is K × the sim rate, at most max_wall_hz
    assert cfg.sim_rate_hz(0.5) == 10.0 and cfg.sim_rate_hz(1.0) == 8.0 and cfg.sim_rate_hz(4.0) == 2.0
    assert cfg.sim_rate_hz(math.inf) == 10.0
    for change, match in [({"width_px": 747}, "even"), ({"height_px": 80, "width_px": 100}, "84 px tall"),
                          ({"width_px": 400}, "as wide"), ({"rate_hz": 0.0}, "rate_hz"),
                          ({"max_wall_hz": float("inf")}, "max_wall_hz"), ({"jpeg_quality": 101}, "jpeg_quality"),
                          ({"width_px": 748.0}, "width_px"), ({"jpeg_chroma": "422"}, "jpeg_chroma"),
                          ({"match_view_texture": 1}, "match_view_texture")]:
        with pytest.raises(ValueError, match=match):
            dataclasses.replace(cfg, **change)


@pytest.mark.parametrize("k, j", GRID)
def test_a_frame_at_a_grid_point_is_the_direct_view(rig, k, j):
    cam, g = rig.camera, rig.camera.geometry
    shot = cam.capture(state_at(rig.placement, grid_to_enu(rig.scene.disk, k, j)), seq=3)
    pose = grid_pose(rig.scene.disk, k, j)
    assert math.isclose(shot.pose.yaw_deg % 360, pose.yaw_deg % 360, abs_tol=1e-6)
    assert math.isclose(shot.pose.pitch_down_deg, pose.pitch_down_deg, abs_tol=1e-6)
    direct = rig.views.rgb[k, j].astype(int)
    raw = np.abs(g.view(shot.rgb).astype(int) - direct)
    assert raw.mean() < 0.2 and np.mean(raw.max(axis=-1) > 8) < 0.005      # an edge pixel may move
    jpeg = np.abs(g.view(decode_jpeg(shot.frame.jpeg)).astype(int) - direct)
    assert jpeg.mean() < 3.0                                                  # plus JPEG noise
    assert bool(rig.views.visible[k, j]) == (shot.truth.box is not None)
    if shot.truth.box is not None:
        assert np.abs(g.box_to_view(shot.truth.box) - rig.views.box[k, j]).max() <= 1.0
        assert abs(shot.view_px - rig.views.visible_px[k, j]) <= 0.02 * rig.views.visible_px[k, j] + 2


def test_the_payloads_carry_the_pose_the_stamp_and_the_truth(rig):
    enu = grid_to_enu(rig.scene.disk, 2, 11)
    shot = rig.camera.capture(state_at(rig.placement, enu, t_s=7.25), seq=41)
    frame = decode_frame(encode_frame(shot.frame))
    assert (frame.seq, frame.stamp_s, frame.width_px, frame.height_px) == (41, 7.25, 748, 420)
    assert np.allclose(frame.position_enu_m, enu, atol=1e-6)
    assert decode_jpeg(frame.jpeg).shape == (420, 748, 3)
    truth = decode_truth(encode_truth(shot.truth))
    assert truth.frame_stamp_s == 7.25 and (truth.width_px, truth.height_px) == (748, 420)
    x1, y1, x2, y2 = truth.box
    assert 164 <= x1 < x2 <= 584 and 0 <= y1 < y2 <= 420                   # inside the centre square


def _rotate(q, v):
    w, x, y, z = q
    u = np.array([x, y, z])
    return v + 2.0 * np.cross(u, np.cross(u, v) + w * v)


@pytest.mark.parametrize("k, j", [(5, 0), (1, 7), (4, 22)])
def test_orientation_maps_camera_axes_to_enu(k, j):
    pose = grid_pose(DEFAULT_DISK, k, j)
    q = orientation_wxyz(pose)
    assert math.isclose(sum(c * c for c in q), 1.0, abs_tol=1e-12)
    _, forward, up, right = camera_axes(pose)
    assert np.allclose(_rotate(q, np.array([0.0, 0.0, 1.0])), forward)    # z forward
    assert np.allclose(_rotate(q, np.array([1.0, 0.0, 0.0])), right)      # x right
    assert np.allclose(_rotate(q, np.array([0.0, 1.0, 0.0])), -up)        # y down


def test_truth_counts_what_the_view_samples():
    g = FrameGeometry(748, 420)
    mask = np.zeros((420, 748), np.uint8)
    mask[100:140, 299:339] = 1                  # 8 × 8 blocks of 5 × 5 (samples at rows 102, 107, ...)
    box, count = frame_truth(mask, g, 1, 18)
    assert count == 64 and box == (299.0, 100.0, 339.0, 140.0)
    thin = np.zeros_like(mask)
    thin[:, 303:305] = 1                        # a 2-px pole between the view's sample columns 301 and 306
    assert frame_truth(thin, g, 1, 18) == (None, 0)
    wing = np.zeros_like(mask)
    wing[100:200, 10:150] = 1                   # only in the left wing, outside the trainee's view
    assert frame_truth(wing, g, 1, 18) == (None, 0)
    small = np.zeros_like(mask)
    small[200:215, 400:425] = 1                 # 3 × 5 = 15 view px, under the 18 px threshold
    assert frame_truth(small, g, 1, 18) == (None, 15)
    other = FrameGeometry(600, 336)             # not an odd multiple: the centre square's area counts
    mask = np.zeros((336, 600), np.uint8)
    mask[10:30, 200:240] = 1                    # 800 px × (84/336)² = 50 view px
    box, count = frame_truth(mask, other, 1, 18)
    assert count == 50 and box == (200.0, 10.0, 240.0, 30.0)
