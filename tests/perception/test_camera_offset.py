"""scripts/camera_offset.py: its scorer trains on one set of views and scores another (with the same
set it is perception.study.ap_at), and its camera path takes each frame the given distance from
the grid point (the real SITL camera, its captures recorded on the way)."""
import math

import numpy as np
import pytest

from tests.scripts import load_script


def _script():
    return load_script("camera_offset")


@pytest.fixture(scope="module")
def scene_views():
    from perception.world import generate_scene, seeds
    from perception.world.render import SceneRenderer
    scene = generate_scene(int(seeds.VAL_SEEDS[3]))
    renderer = SceneRenderer(sizes=(84,))
    try:
        yield scene, renderer, renderer.render_disk(scene, sizes=(84,))[84]
    finally:
        renderer.close()


def test_trained_on_the_scored_views_it_is_the_studys_ap(scene_views):
    from perception import study
    from perception.trainee import Trainee
    scene, _, dv = scene_views
    k, j = dv.box.shape[:2]
    d = study.SceneData(0, scene.subject.type, k, j, dv.rgb.reshape(k * j, 84, 84, 3),
                        dv.box.reshape(k * j, 4).astype(np.float32), np.zeros((k * j, 0, 4), np.float32))
    schedule = study.oracle_schedule(d, 6, seed=0)
    trainee = Trainee()
    want = study.ap_at(trainee, trainee.prepare_views(d.rgb), d, schedule, [0, 3, 6])
    assert _script().trained_then_scored(trainee, d, d, schedule, [0, 3, 6]) == pytest.approx(list(want), abs=0)
    # trained on other views (the same ones upside down, boxes with them), it still scores the direct ones
    flip = np.ascontiguousarray(d.rgb[:, ::-1])
    box = d.box.copy()
    box[:, [1, 3]] = 84 - d.box[:, [3, 1]]
    other = study.SceneData(0, scene.subject.type, k, j, flip, box, d.confusor_box)
    p0_other = trainee.average_precision_cached(trainee.prepare_views(flip), np.arange(k * j), box)
    got = _script().trained_then_scored(trainee, other, d, schedule, [0, 3])
    assert got[0] == want[0] != p0_other and got[1] != want[1]


def test_each_frame_is_taken_the_offset_from_its_grid_point(scene_views):
    from flight.geometry import all_grid_points, grid_to_enu
    from hil.sim.camera import CameraConfig, SitlCamera
    mod = _script()
    scene, renderer, _ = scene_views
    placement = mod.DiskPlacement.default(*mod.HOME, scene.disk)
    camera = SitlCamera(scene, placement, renderer, CameraConfig())
    seen, real = [], camera.capture

    def capture(state, seq):                      # the real capture, its position kept
        seen.append((state.north_m, state.east_m, state.up_m))
        return real(state, seq)
    camera.capture = capture
    views, boxes = mod.camera_path(camera, placement, 1.0, np.random.default_rng(0))
    points = all_grid_points(scene.disk)
    assert views.shape == (len(points), 84, 84, 3) and boxes.shape == (len(points), 4)
    home = np.asarray(placement.home_enu_m)
    for (north, east, up), (k, j) in zip(seen, points):
        e, n, u = np.asarray(grid_to_enu(scene.disk, k, j)) - home
        assert math.hypot(east - e, north - n) == pytest.approx(1.0, abs=1e-6) and up == pytest.approx(u, abs=1e-6)
