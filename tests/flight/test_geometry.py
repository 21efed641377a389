"""The exploration disk: the paper's numbers, grid <-> ENU <-> lat/lon round trips, conventions."""
import math

import pytest
from hypothesis import given, strategies as st

from flight.geometry import (DEFAULT_DISK, DiskConfig, DiskFrame, GeoOrigin, all_grid_points,
                             enu_to_polar, grid_pose, grid_to_enu, snap_to_grid, yaw_to_centre_deg)


def test_paper_parameters():
    d = DEFAULT_DISK
    assert d.h_m == pytest.approx(30.0)
    assert d.r_max_m == pytest.approx(51.9615, abs=1e-4)
    assert d.dr_m == pytest.approx(8.66, abs=5e-3)
    assert d.n_angles == 30 and d.n_views == 180
    assert d.radius_m(0) == pytest.approx(d.r_min_m)
    assert d.radius_m(5) == pytest.approx(d.r_max_m)
    assert len(all_grid_points(d)) == 180


def test_every_grid_point_sits_on_the_disk_at_line_of_sight_d_on_the_outer_orbit():
    d = DEFAULT_DISK
    for k, j in all_grid_points(d):
        e, n, u = grid_to_enu(d, k, j)
        assert math.hypot(e, n) == pytest.approx(d.radius_m(k))
        assert u == pytest.approx(d.h_m)
        if k == d.n_orbits - 1:
            assert math.sqrt(e * e + n * n + u * u) == pytest.approx(d.d_m)


def test_increasing_alpha_moves_the_drone_to_its_left():
    d = DEFAULT_DISK
    e0, n0, _ = grid_to_enu(d, 5, 0)   # due north of the centre, looking south
    e1, n1, _ = grid_to_enu(d, 5, 1)
    pose = grid_pose(d, 5, 0)
    assert pose.yaw_deg == pytest.approx(180.0)
    # Facing south, the camera's left is east.
    assert e1 - e0 > 0


def test_pose_looks_at_the_centre():
    d = DEFAULT_DISK
    for k, j in all_grid_points(d):
        pose = grid_pose(d, k, j)
        assert pose.yaw_deg == pytest.approx(yaw_to_centre_deg(pose.east_m, pose.north_m))
        assert pose.pitch_down_deg == pytest.approx(math.degrees(math.atan2(d.h_m, d.radius_m(k))))
    assert grid_pose(d, 5, 0).pitch_down_deg == pytest.approx(30.0)


def test_snap_round_trip_and_wrap():
    d = DEFAULT_DISK
    for k, j in all_grid_points(d):
        e, n, _ = grid_to_enu(d, k, j)
        assert snap_to_grid(d, e + 0.3, n - 0.3) == (k, j)
    assert d.alpha_deg(30) == 0.0 and d.alpha_deg(-1) == pytest.approx(348.0)
    r, b = enu_to_polar(-1.0, 0.0)
    assert r == 1.0 and b == pytest.approx(270.0)


@given(st.floats(-80, 80), st.floats(-179, 179), st.floats(-100, 3000))
def test_geodetic_round_trip(lat, lon, alt):
    frame = DiskFrame(GeoOrigin(lat, lon, alt))
    for k, j in [(0, 0), (5, 7), (3, 29)]:
        lat_p, lon_p, alt_p = frame.grid_to_geodetic(k, j)
        assert frame.geodetic_to_grid(lat_p, lon_p) == (k, j)
        e, n, u = frame.geodetic_to_enu(lat_p, lon_p, alt_p)
        assert (e, n, u) == pytest.approx(grid_to_enu(frame.disk, k, j), abs=1e-6)
        assert alt_p == pytest.approx(alt + frame.disk.h_m, abs=0.01)


@pytest.mark.parametrize("kwargs", [dict(theta_deg=0), dict(d_m=-1), dict(n_orbits=0),
                                    dict(dalpha_deg=7), dict(fov_deg=200)])
def test_bad_config_is_refused_with_the_field_name(kwargs):
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        DiskConfig(**kwargs)


def test_bad_grid_and_origin():
    with pytest.raises(ValueError, match="orbit index"):
        grid_to_enu(DEFAULT_DISK, 6, 0)
    with pytest.raises(ValueError, match="angle index"):
        grid_to_enu(DEFAULT_DISK, 0, 30)
    with pytest.raises(ValueError, match="latitude"):
        GeoOrigin(91.0, 0.0)
