"""Primitive meshes, object shapes, the camera model and the mask-to-box rules (pure numpy)."""
import numpy as np
import pytest

from flight.geometry import DEFAULT_DISK, CameraPose, grid_pose
from perception.world import primitives as P
from perception.world import shapes, truth
from perception.world.camera import camera_axes, project

PRIMS = {
    "box": P.box(1.0, 2.0, 0.5), "cylinder": P.cylinder(1.0, 2.0), "cone": P.cone(1.5, 2.0),
    "ellipsoid": P.ellipsoid(1.0, 2.0, 3.0), "dome": P.dome(1.0, 1.0, 2.0), "capsule": P.capsule(0.5, 1.0),
    "pyramid": P.pyramid(1.0, 1.0, 2.0), "prism": P.prism([(0, 0), (2, 0), (1, 1.5)], 0.0, 1.0),
}


@pytest.mark.parametrize("name", PRIMS)
def test_primitives_are_closed_outward_and_consistently_wound(name):
    m = PRIMS[name]
    assert m.faces.min() >= 0 and m.faces.max() < len(m.vertices)
    assert np.allclose(np.linalg.norm(m.normals, axis=1), 1.0)
    v, f = m.vertices, m.faces
    face_n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    assert np.all(np.linalg.norm(face_n, axis=1) > 0)                  # no degenerate triangles
    centroid = v.mean(axis=0)                                           # convex: outward = away from centre
    assert np.all(np.einsum("ij,ij->i", face_n, v[f].mean(axis=1) - centroid) > 0)
    assert np.all(np.einsum("ij,ij->i", face_n, m.normals[f].sum(axis=1)) > 0)
    # closed surface: the divergence theorem gives a positive volume
    volume = np.einsum("ij,ij->i", v[f[:, 0]], np.cross(v[f[:, 1]], v[f[:, 2]])).sum() / 6.0
    assert volume > 0


def test_transform_keeps_normals_unit_and_perpendicular_after_stretch():
    m = P.ellipsoid(1.0, 1.0, 1.0).transformed(rotation=P.rot_z(30.0), translation=(1, 2, 3), scale=(3.0, 1.0, 0.5))
    assert np.allclose(np.linalg.norm(m.normals, axis=1), 1.0)
    # on the ellipsoid x²/9 + y²/1 + z²/0.25 = 1 (before rotation) the normal is the gradient
    local = (m.vertices - (1, 2, 3)) @ P.rot_z(30.0)
    grad = local / np.array([9.0, 1.0, 0.25])
    grad = grad @ P.rot_z(30.0).T
    grad /= np.linalg.norm(grad, axis=1, keepdims=True)
    assert np.allclose(np.einsum("ij,ij->i", grad, m.normals), 1.0, atol=1e-9)
    with pytest.raises(ValueError):
        P.box(1, 1, 1).transformed(scale=(1.0, 0.0, 1.0))


@pytest.mark.parametrize("type_name", list(shapes.RECIPES))
def test_every_type_stands_on_the_ground_centred(type_name):
    mesh, slots, size = shapes.base_mesh(type_name)
    lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    assert lo[2] == pytest.approx(0.0) and hi[2] == pytest.approx(size[2])
    assert (lo[0] + hi[0]) == pytest.approx(0.0, abs=1e-9) and (lo[1] + hi[1]) == pytest.approx(0.0, abs=1e-9)
    assert slots.shape == (len(mesh.vertices),) and set(slots) <= set(range(shapes.N_SLOTS))


def test_train_and_ship_are_long_and_asymmetric():
    for t in ("train", "ship"):
        length, width, _ = shapes.base_size_m(t)
        assert length > 3.5 * width
        v = shapes.base_mesh(t)[0].vertices
        front, back = v[v[:, 0] > 0], v[v[:, 0] < 0]
        assert abs(front[:, 2].max() - back[:, 2].max()) > 0.3 or abs(len(front) - len(back)) > 50
    with pytest.raises(ValueError, match="unknown object type"):
        shapes.base_mesh("zeppelin")


def test_camera_axes_are_orthonormal_and_look_at_the_centre():
    for k, j in [(0, 0), (3, 7), (5, 29)]:
        pose = grid_pose(DEFAULT_DISK, k, j)
        pos, f, u, r = camera_axes(pose)
        assert np.allclose([f @ f, u @ u, r @ r], 1.0) and np.allclose([f @ u, f @ r, u @ r], 0.0, atol=1e-12)
        assert u[2] > 0                                                    # no roll, upright image
        assert np.allclose(np.cross(-pos, f), 0.0, atol=1e-9)              # optical axis through the centre
        uv, depth = project(pose, [0.0, 0.0, 0.0], 84, DEFAULT_DISK.fov_deg)
        assert np.allclose(uv, 42.0) and depth[0] == pytest.approx(np.linalg.norm(pos))


def test_projection_orientation_east_is_right_for_a_camera_facing_north():
    pose = CameraPose(0.0, -50.0, 0.0, 0.0, 0.0)                           # facing north, level
    (ue, ve), (uu, vu) = project(pose, [[5.0, 0.0, 0.0], [0.0, 0.0, 5.0]], 100, 40.0)[0]
    assert ue > 50 and ve == pytest.approx(50.0)
    assert vu < 50 and uu == pytest.approx(50.0)
    with pytest.raises(ValueError):
        camera_axes(CameraPose(0.0, 0.0, float("nan"), 0.0, 10.0))
    with pytest.raises(ValueError):
        camera_axes(CameraPose(0.0, 0.0, 10.0, 0.0, 95.0))


def test_instance_boxes_are_pixel_edge_bounds():
    mask = np.zeros((3, 20, 30), np.uint8)
    mask[0, 5:9, 10:17] = 1                 # rows 5..8, cols 10..16
    mask[1, 0, 29] = 1
    mask[2, 3:5, 3:5] = 2
    box, count = truth.instance_boxes(mask, 1)
    assert box[0].tolist() == [10, 5, 17, 9] and count[0] == 28
    assert box[1].tolist() == [29, 0, 30, 1] and count[1] == 1
    assert np.all(np.isnan(box[2])) and count[2] == 0
    with pytest.raises(ValueError):
        truth.instance_boxes(mask[0], 1)


def test_visibility_fraction_threshold_and_consistency():
    mask = np.zeros((2, 10, 10), np.uint8)
    mask[0, :4, :5] = 1                     # 20 px visible of 40
    mask[1, 0, :3] = 1                      # 3 px visible of 3
    box, visible, frac, count = truth.visibility(mask, np.array([40, 3]), 1, min_px=8)
    assert visible.tolist() == [True, False] and frac.tolist() == [0.5, 1.0]
    assert np.all(np.isnan(box[1])) and box[0].tolist() == [0, 0, 5, 4]
    with pytest.raises(ValueError, match="more visible pixels"):
        truth.visibility(mask, np.array([10, 3]), 1, min_px=8)
    assert truth.min_visible_px(84) == 18 and truth.min_visible_px(32) == 8
    with pytest.raises(ValueError):
        truth.min_visible_px(0)
