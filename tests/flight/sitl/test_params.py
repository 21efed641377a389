"""MAVLink parameters: PX4's byte-for-byte integer packing and the PARAM_SET acceptance rules."""
import math
import struct

import pytest

from flight.sitl.params import (MAV_PARAM_TYPE_INT32, MAV_PARAM_TYPE_REAL32, PARAM_SPECS, ParamError,
                                ParamStore, pack_int32, unpack_int32)


def test_int32_packing_is_bytewise():
    for value in (0, 1, 2, 10, -1, 123456, 2**31 - 1):
        wire = pack_int32(value)
        assert struct.pack("<f", wire) == struct.pack("<i", value)
        assert unpack_int32(wire) == value
    assert pack_int32(10) != 10.0  # a float cast would read back garbage on MAVSDK's side


def test_defaults_are_inside_their_ranges_and_documented():
    store = ParamStore()
    assert len(store) == len(PARAM_SPECS)
    for spec in PARAM_SPECS:
        assert spec.min <= store[spec.name] <= spec.max
        assert spec.doc and len(spec.name) <= 16


def test_set_from_wire_real_and_int():
    store = ParamStore()
    store.set_from_wire("MIS_TAKEOFF_ALT", 30.0, MAV_PARAM_TYPE_REAL32)
    assert store["MIS_TAKEOFF_ALT"] == 30.0
    store.set_from_wire("COM_DL_LOSS_T", pack_int32(20), MAV_PARAM_TYPE_INT32)
    assert store["COM_DL_LOSS_T"] == 20
    wire, ptype = store.wire_value("COM_DL_LOSS_T")
    assert ptype == MAV_PARAM_TYPE_INT32 and unpack_int32(wire) == 20
    assert store.wire_value("MIS_TAKEOFF_ALT") == (30.0, MAV_PARAM_TYPE_REAL32)


@pytest.mark.parametrize("name,wire,ptype,match", [
    ("MIS_TAKEOFF_ALT", 30.0, MAV_PARAM_TYPE_INT32, "type"),
    ("COM_DL_LOSS_T", 20.0, MAV_PARAM_TYPE_REAL32, "type"),
    ("MIS_TAKEOFF_ALT", math.nan, MAV_PARAM_TYPE_REAL32, "finite"),
    ("MIS_TAKEOFF_ALT", 500.0, MAV_PARAM_TYPE_REAL32, "outside"),
    ("NAV_DLL_ACT", pack_int32(7), MAV_PARAM_TYPE_INT32, "outside"),
    ("NO_SUCH_PARAM", 1.0, MAV_PARAM_TYPE_REAL32, "unknown"),
    ("MAV_SYS_ID", pack_int32(3), MAV_PARAM_TYPE_INT32, "read-only"),
])
def test_rejected_sets_leave_the_value(name, wire, ptype, match):
    store = ParamStore()
    before = {spec.name: store[spec.name] for spec in PARAM_SPECS}
    with pytest.raises(ParamError, match=match):
        store.set_from_wire(name, wire, ptype)
    assert {spec.name: store[spec.name] for spec in PARAM_SPECS} == before


def test_index_lookup_and_overrides():
    store = ParamStore({"MPC_XY_CRUISE": 2.5})
    assert store["MPC_XY_CRUISE"] == 2.5
    i = store.index_of("MPC_XY_CRUISE")
    assert store.name_at(i) == "MPC_XY_CRUISE"
    with pytest.raises(ParamError, match="index"):
        store.name_at(len(store))
    with pytest.raises(ParamError, match="integer"):
        ParamStore({"COM_DL_LOSS_T": 10.5})
