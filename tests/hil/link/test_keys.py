"""Key expressions live under curiosity/{vehicle}/; names that could widen a key are refused."""
import pytest

from hil.link.keys import KeyNameError, VehicleKeys, check_name


def test_every_key_sits_under_the_vehicle():
    keys = VehicleKeys("uav-7")
    assert keys.camera_frame == "curiosity/uav-7/camera/frame"
    assert keys.sim_truth == "curiosity/uav-7/sim/truth"
    assert keys.sim_views == "curiosity/uav-7/sim/views"
    assert keys.annotation_request == "curiosity/uav-7/annotation/request"
    assert keys.annotation_reply == "curiosity/uav-7/annotation/reply"
    assert keys.status == "curiosity/uav-7/status"
    assert keys.operator("alice") == "curiosity/uav-7/operator/alice"
    assert keys.operators == "curiosity/uav-7/operator/*"
    assert VehicleKeys().vehicle == "sitl"


@pytest.mark.parametrize("name", ["", "a/b", "*", "**", "a*", "$x", "a?b", "a#b", "a b", "é", ".hidden",
                                  "-x", "x\n", "a" * 65, None, 3, b"ab"])
def test_unsafe_names_are_refused(name):
    with pytest.raises(KeyNameError, match="vehicle"):
        VehicleKeys(name)
    with pytest.raises(KeyNameError, match="operator name"):
        VehicleKeys("v").operator(name)


@pytest.mark.parametrize("name", ["a", "A9", "op_1", "op-1.b", "9" * 64])
def test_safe_names_pass(name):
    assert check_name(name) == name


def test_operator_name_is_read_back_from_its_token_key_only():
    keys = VehicleKeys("v1")
    assert keys.operator_name(keys.operator("bob")) == "bob"
    for key in ("curiosity/v2/operator/bob", "curiosity/v1/operator/a/b", "curiosity/v1/status"):
        with pytest.raises(KeyNameError):
            keys.operator_name(key)
