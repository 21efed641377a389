"""Rendering with real MuJoCo (MUJOCO_GL=egl, Mesa): disk views, masks, boxes, occlusion, poses.

pycocotools (the project's AP reference) is the independent reference for box-from-mask here.
"""
import dataclasses
import math

import numpy as np
import pytest
from pycocotools import mask as coco_mask

from flight.geometry import DEFAULT_DISK, grid_pose, grid_to_enu
from perception.world import SceneObject, SceneRenderer, generate_scene, truth
from perception.world.camera import project
from perception.world.render import _grid_axes


@pytest.fixture(scope="module")
def renderer():
    with SceneRenderer(sizes=(84, 64)) as r:
        yield r


@pytest.fixture(scope="module")
def views(renderer):
    return renderer.render_disk(generate_scene(3))


def test_disk_views_have_the_documented_shapes(views):
    assert set(views) == {84, 64}
    for n, v in views.items():
        assert v.size == n and v.rgb.shape == (6, 30, n, n, 3) and v.rgb.dtype == np.uint8
        assert v.mask.shape == (6, 30, n, n) and v.mask.dtype == np.uint8
        assert v.box.shape == (6, 30, 4) and v.box.dtype == np.float32
        assert v.visible.shape == (6, 30) and v.visible.dtype == bool
        assert v.visible_frac.shape == (6, 30) and v.visible_frac.dtype == np.float32
        assert v.confusor_box.shape == (6, 30, 2, 4)
        assert set(np.unique(v.mask)) <= set(range(len(v.scene.objects) + 1))
        assert v.rgb.std() > 10                                            # not a blank image


def test_same_seed_identical_arrays_different_seed_different(renderer, views):
    again = renderer.render_disk(generate_scene(3))[84]           # (the renderer built another scene between)
    renderer.render_disk(generate_scene(4), sizes=(84,))
    third = renderer.render_disk(generate_scene(3), sizes=(84,))[84]
    for v in (again, third):
        for name in ("rgb", "mask", "visible", "visible_frac", "visible_px"):
            assert np.array_equal(getattr(v, name), getattr(views[84], name)), name
        assert np.array_equal(v.box, views[84].box, equal_nan=True)
    other = renderer.render_disk(generate_scene(9), sizes=(84,))[84]
    assert np.mean(other.rgb != views[84].rgb) > 0.3


def test_every_camera_sits_on_its_grid_point_looking_at_the_aim_point():
    for (k, j), (pos, forward, up) in zip([(k, j) for k in range(6) for j in range(30)], _grid_axes(DEFAULT_DISK)):
        assert np.allclose(pos, grid_to_enu(DEFAULT_DISK, k, j))
        assert np.allclose(forward, -pos / np.linalg.norm(pos))


def test_subject_projects_near_the_image_centre_within_the_aim_error(views):
    v = views[84]
    scene = v.scene
    centre = np.array([scene.subject.east_m, scene.subject.north_m, 0.0])
    aim_err = math.hypot(*scene.aim_offset_m)
    half_fov = math.radians(scene.disk.fov_deg / 2)
    for k in range(6):
        for j in range(30):
            pose = grid_pose(scene.disk, k, j)
            (u, vv), = project(pose, centre, 84, scene.disk.fov_deg)[0]
            rng = np.linalg.norm(pose.position_enu_m)
            bound_px = 42 * math.tan(math.asin(min(1.0, aim_err / rng))) / math.tan(half_fov) + 0.5
            assert math.hypot(u - 42, vv - 42) <= bound_px
            if v.visible_frac[k, j] > 0.99:
                # the rendered subject (its visible box) really is where the camera model puts it
                x1, y1, x2, y2 = v.box[k, j]
                (cu, cv), = project(pose, centre + [0, 0, scene.subject.height_m / 2], 84, scene.disk.fov_deg)[0]
                assert x1 - 1 <= cu <= x2 + 1 and y1 - 1 <= cv <= y2 + 1


def test_boxes_agree_with_the_mask_and_with_pycocotools(views):
    for n, v in views.items():
        min_px = truth.min_visible_px(n)
        for k in range(6):
            for j in range(30):
                m = v.mask[k, j] == 1
                count = int(m.sum())
                assert v.visible_px[k, j] == count
                assert v.visible[k, j] == (count >= min_px)
                if not v.visible[k, j]:
                    assert np.all(np.isnan(v.box[k, j]))
                    continue
                x, y, w, h = coco_mask.toBbox(coco_mask.encode(np.asfortranarray(m.astype(np.uint8))))
                assert v.box[k, j].tolist() == [x, y, x + w, y + h]
                for c, cid in enumerate(v.scene.instance_ids()["confusor"]):
                    cm = v.mask[k, j] == cid
                    assert np.isnan(v.confusor_box[k, j, c, 0]) == (cm.sum() < min_px)
        assert 0.0 <= v.visible_frac.min() and v.visible_frac.max() <= 1.0
        assert v.visible.mean() > 0.8                                   # the subject is in most views


def _occluded_scene(seed: int, k: int, j: int):
    """A scene without obstructions except one tall tower between the subject and view (k, j)."""
    base = generate_scene(seed, n_obs=0)
    cam = np.array(grid_to_enu(base.disk, k, j)[:2])
    subj = np.array([base.subject.east_m, base.subject.north_m])
    direction = (cam - subj) / np.linalg.norm(cam - subj)
    e, n = subj + direction * (base.subject.radius_m + 6.0)
    tower = SceneObject(kind="obstruction", type="tower", east_m=float(e), north_m=float(n), yaw_deg=0.0,
                        size_m=(4.0, 4.0, 20.0), hue=0.0, saturation=0.0, value=0.5)
    return dataclasses.replace(base, obstructions=(tower,), n_obs=1), base


def test_an_obstruction_hiding_the_subject_lowers_its_visible_fraction(renderer):
    seed = next(s for s in range(100) if generate_scene(s, n_obs=0).subject.type == "cube")
    scene, clear = _occluded_scene(seed, 5, 0)
    hidden = renderer.render_disk(scene, sizes=(84,))[84]
    free = renderer.render_disk(clear, sizes=(84,))[84]
    f = hidden.visible_frac[5]
    assert f[0] < 0.5
    assert f[0] < f[1] and f[0] < f[29]                       # lower than its neighbours
    assert free.visible_frac[5, 0] > 0.99 and f[15] > 0.99      # the other side is not hidden
    assert hidden.visible_px[5, 0] < free.visible_px[5, 0]


def test_render_pose_matches_the_disk_view(renderer, views):
    v = views[84]
    for k, j in [(0, 0), (2, 11), (5, 29)]:
        rgb, mask = renderer.render_pose(v.scene, grid_pose(v.scene.disk, k, j), 84)
        assert rgb.shape == (84, 84, 3) and mask.shape == (84, 84)
        assert np.mean(mask != v.mask[k, j]) < 1e-3            # an edge pixel may move, nothing more
        diff = np.abs(rgb.astype(int) - v.rgb[k, j].astype(int))
        assert np.mean(diff.max(axis=-1) > 0) < 0.01 and np.mean(diff) < 0.5   # texture sampling differs by a few px


def test_render_pose_from_a_low_oblique_pose_and_bad_input(renderer, views):
    from flight.geometry import look_at_pose
    scene = dataclasses.replace(generate_scene(3, n_obs=0), confusors=())     # nothing in the way
    s = scene.subject
    pose = look_at_pose(s.east_m + 20.0, s.north_m, 5.0, (s.east_m, s.north_m, s.height_m / 2))
    rgb, mask = renderer.render_pose(scene, pose, 128)
    assert rgb.shape == (128, 128, 3) and (mask == 1).sum() > 500        # close up: the subject fills the view
    from flight.geometry import CameraPose
    sky, sky_mask = renderer.render_pose(scene, CameraPose(0.0, 0.0, 2.0, 0.0, -30.0), 32)   # looking up
    assert np.all(sky_mask == 0) and sky[..., 2].mean() > sky[..., 0].mean() + 20           # a blue sky
    with pytest.raises(ValueError, match="size"):
        renderer.render_pose(scene, pose, 8)
    with pytest.raises(ValueError, match="not finite"):
        renderer.render_pose(scene, dataclasses.replace(pose, yaw_deg=float("nan")), 84)
    with pytest.raises(ValueError, match="sizes"):
        SceneRenderer(sizes=(4,))


def test_views_are_the_same_whatever_the_tile_layout(views):
    """A small buffer forces several passes of 4×4 tiles instead of one 30×6 sheet."""
    from perception.world.render import RenderConfig
    with SceneRenderer(sizes=(64,), config=RenderConfig(max_buffer_px=256, max_pose_size=256)) as small:
        v = small.render_disk(views[64].scene)[64]
    # rasterisation at another buffer position may move a rare edge pixel, nothing more
    assert np.mean(v.mask != views[64].mask) < 1e-4
    assert np.abs(v.visible_frac - views[64].visible_frac).max() < 0.01
    assert np.mean(v.rgb != views[64].rgb) < 1e-3


def test_render_camera_centre_square_is_the_square_render(renderer, views):
    """A wide frame keeps the vertical field of view: its centre H×H square is render_pose at H."""
    scene = views[84].scene
    for pose in (grid_pose(scene.disk, 5, 0), grid_pose(scene.disk, 1, 13)):
        rgb, mask = renderer.render_camera(scene, pose, 340, 180)
        assert rgb.shape == (180, 340, 3) and rgb.dtype == np.uint8 and mask.shape == (180, 340)
        square, square_mask = renderer.render_pose(scene, pose, 180)
        x0 = (340 - 180) // 2
        assert np.mean(mask[:, x0:x0 + 180] != square_mask) < 1e-3
        diff = np.abs(rgb[:, x0:x0 + 180].astype(int) - square.astype(int))
        assert np.mean(diff.max(axis=-1) > 0) < 1e-3 and np.mean(diff) < 0.05
        # the wings see more of the ground to the sides: not a stretched copy of the square
        assert np.mean(rgb[:, :x0] != square[:, :x0]) > 0.05
    with pytest.raises(ValueError, match="width_px"):
        renderer.render_camera(scene, pose, 8, 84)
    with pytest.raises(ValueError, match="height_px"):
        renderer.render_camera(scene, pose, 2000, 1100)
    with pytest.raises(ValueError, match="texture_lod_bias"):
        renderer.render_camera(scene, pose, 340, 180, texture_lod_bias=-1.0)


def test_a_texture_lod_bias_filters_the_ground_as_the_smaller_render(renderer, views):
    """A 5× taller frame samples the 84 view's rays at its block centres; with the ground's mipmaps
    biased by log2(5) those pixels are the 84 render's, not a finer filtering of the ground."""
    v = views[84]
    scene = v.scene
    for k, j in [(5, 3), (2, 20)]:
        pose = grid_pose(scene.disk, k, j)
        plain, _ = renderer.render_camera(scene, pose, 420, 420)
        biased, mask = renderer.render_camera(scene, pose, 420, 420, texture_lod_bias=math.log2(5))
        direct = v.rgb[k, j].astype(int)
        off = np.abs(plain[2::5, 2::5].astype(int) - direct).mean()
        on = np.abs(biased[2::5, 2::5].astype(int) - direct).mean()
        assert on < 0.1 and on < off
        assert np.mean(mask[2::5, 2::5] != v.mask[k, j]) < 1e-3
    again, _ = renderer.render_camera(scene, pose, 420, 420)          # the bias does not stay behind
    assert np.array_equal(again, plain)
