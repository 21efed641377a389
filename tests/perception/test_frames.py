"""FrameGeometry: the trainee's view of a wide camera frame, and boxes between the two (pure numpy)."""
import numpy as np
import pytest

from perception.frames import FrameGeometry

CAMERA = FrameGeometry(748, 420)          # the SITL camera's default: height 5 × 84


def test_the_default_camera_decimates_exactly_by_five_about_the_centre_square():
    assert CAMERA.x0_px == 164 and CAMERA.decimation == 5 and CAMERA.scale == pytest.approx(84 / 420)
    assert FrameGeometry(100, 84).decimation == 1
    assert FrameGeometry(748, 336).decimation is None            # 4 × 84: an even factor has no centre pixel
    assert FrameGeometry(500, 400).decimation is None            # not a multiple of 84


def test_the_view_takes_the_centre_pixel_of_each_block():
    rows, cols = np.meshgrid(np.arange(420), np.arange(748), indexing="ij")
    frame = np.zeros((420, 748, 3), np.uint8)
    frame[..., 0], frame[..., 1] = rows % 256, (cols - 164) % 256     # each pixel says where it is
    frame[..., 2] = (cols < 164) | (cols >= 164 + 420)                 # 1 outside the centre square
    view = CAMERA.view(frame)
    assert view.shape == (84, 84, 3) and view.dtype == np.uint8 and view.flags.c_contiguous
    i = np.arange(84)
    assert np.array_equal(view[:, 0, 0], (5 * i + 2) % 256)            # rows 2, 7, ..., 417
    assert np.array_equal(view[0, :, 1], (5 * i + 2) % 256)            # columns 164 + 2, ...
    assert not view[..., 2].any()                                      # nothing from the sides


def test_other_heights_fall_back_to_an_area_resize():
    g = FrameGeometry(500, 336)
    frame = np.zeros((336, 500, 3), np.uint8)
    frame[:, g.x0_px:g.x0_px + 336] = 200
    frame[:, g.x0_px:g.x0_px + 4] = 0                                  # one view column of black
    view = g.view(frame)
    assert view.shape == (84, 84, 3)
    assert np.all(view[:, 0] == 0) and np.all(view[:, 1:] == 200)


def test_boxes_round_trip_between_view_and_frame():
    for geometry in (CAMERA, FrameGeometry(500, 336), FrameGeometry(84, 84)):
        view_box = np.array([10.0, 20.5, 40.25, 83.0])
        frame_box = geometry.box_to_frame(view_box)
        assert frame_box.dtype == np.float64
        assert np.allclose(geometry.box_to_view(frame_box), view_box, atol=1e-5)
    assert np.allclose(CAMERA.box_to_frame([0, 0, 84, 84]), [164, 0, 584, 420])
    assert np.allclose(CAMERA.box_to_view([164, 0, 584, 420]), [0, 0, 84, 84])


def test_frame_boxes_are_clipped_to_the_view_or_dropped():
    out = CAMERA.box_to_view([100.0, -10.0, 200.0, 50.0])              # reaches left of the square and above
    assert out.dtype == np.float32 and np.allclose(out, [0.0, 0.0, 36 / 5, 10.0])
    assert CAMERA.box_to_view([0.0, 0.0, 164.0, 420.0]) is None          # entirely in the left wing
    assert CAMERA.box_to_view([600.0, 10.0, 748.0, 20.0]) is None        # in the right wing
    assert CAMERA.box_to_view([300.0, 420.0, 310.0, 430.0]) is None      # below the frame


@pytest.mark.parametrize("box", [[1, 2, 3], [1, 2, 3, float("nan")], [5, 5, 5, 9], [5, 9, 8, 2], "box"])
def test_bad_boxes_raise(box):
    with pytest.raises(ValueError, match="box"):
        CAMERA.box_to_view(box)
    with pytest.raises(ValueError, match="box"):
        CAMERA.box_to_frame(box)


def test_bad_shapes_raise():
    with pytest.raises(ValueError, match="height_px"):
        FrameGeometry(100, 0)
    with pytest.raises(ValueError, match="width_px"):
        FrameGeometry(True, 84)
    with pytest.raises(ValueError, match="as wide as tall"):
        FrameGeometry(300, 420)
    with pytest.raises(ValueError, match="below the view size"):
        FrameGeometry(100, 80)
    with pytest.raises(ValueError, match=r"uint8 \[420, 748, 3\]"):
        CAMERA.view(np.zeros((420, 748), np.uint8))
    with pytest.raises(ValueError, match="uint8"):
        CAMERA.view(np.zeros((420, 748, 3), np.float32))
    with pytest.raises(ValueError, match="748"):
        CAMERA.view(np.zeros((420, 746, 3), np.uint8))
