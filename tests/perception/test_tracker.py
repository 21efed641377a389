"""The tracker on real rendered views: it follows the subject on a stay and across a grid step,
gives up (returns None, below its confidence threshold) when the subject leaves the view, and
rejects bad input."""
from __future__ import annotations

import numpy as np
import pytest

from flight.geometry import CameraPose, grid_pose
from perception.metrics import box_iou
from perception.study import tracking_trials
from perception.tracker import Tracker, TrackerConfig
from tests.perception.conftest import SCENE_SEED


def _iou(a, b) -> float:
    return float(box_iou(np.asarray(a, float)[None], np.asarray(b, float)[None])[0])


def test_tracking_follows_the_box_on_a_stay(scene):
    v = scene.view(5, 0)
    tr = Tracker(TrackerConfig())
    tr.init(scene.rgb[v], scene.box[v])
    for _ in range(5):  # the drone hovers: the same view again and again
        box = tr.update(scene.rgb[v])
        assert box is not None and _iou(box, scene.box[v]) > 0.9
        assert tr.confidence >= TrackerConfig().min_confidence


def test_tracking_is_lost_when_the_subject_leaves_the_view(scene):
    from perception.world import SceneRenderer, generate_scene
    world = generate_scene(SCENE_SEED)
    pose = grid_pose(world.disk, 5, 0)
    away = CameraPose(pose.east_m, pose.north_m, pose.up_m, (pose.yaw_deg + 90.0) % 360.0, pose.pitch_down_deg)
    with SceneRenderer(sizes=(84,)) as renderer:
        rgb, mask = renderer.render_pose(world, away, 84)
    assert not (mask == 1).any()  # the subject is out of the picture
    v = scene.view(5, 0)
    tr = Tracker()
    tr.init(scene.rgb[v], scene.box[v])
    assert tr.update(rgb) is None
    assert tr.confidence < TrackerConfig().min_confidence and not tr.tracking
    assert tr.update(scene.rgb[v]) is None  # stays lost until the next init


def test_survival_counts_cover_every_move(scene):
    trials = tracking_trials(scene)
    assert set(trials) == {"stay", "orbit", "radial"}
    ok, lost, wrong = trials["stay"]
    assert ok + lost + wrong == int(scene.visible.sum()) and ok / (ok + lost + wrong) > 0.95
    assert sum(trials["orbit"]) > sum(trials["radial"]) > 0
    # across one grid step it mostly keeps the subject, and rarely swaps to something else
    for move in ("orbit", "radial"):
        ok, lost, wrong = trials[move]
        assert ok / (ok + lost + wrong) > 0.5 and wrong / (ok + lost + wrong) < 0.2, (move, trials[move])


@pytest.mark.parametrize("frame,box,message", [
    (np.zeros((84, 84), np.uint8), [1, 1, 9, 9], "uint8 \\[H, W, 3\\]"),
    (np.zeros((84, 84, 3), np.float32), [1, 1, 9, 9], "uint8 \\[H, W, 3\\]"),
    (np.zeros((84, 84, 3), np.uint8), [1, 1, 1, 9], "zero or negative area"),
    (np.zeros((84, 84, 3), np.uint8), [1, np.nan, 5, 9], "finite"),
    (np.zeros((84, 84, 3), np.uint8), [70, 70, 90, 80], "outside"),
])
def test_bad_input_raises(frame, box, message):
    tr = Tracker()
    with pytest.raises(ValueError, match=message):
        tr.init(frame, box)
    assert not tr.tracking


def test_bad_config_raises():
    with pytest.raises(ValueError, match="min_confidence"):
        TrackerConfig(min_confidence=2.0)
    with pytest.raises(ValueError, match="scales"):
        TrackerConfig(scales=())
