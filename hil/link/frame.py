"""The camera frame payload (``curiosity/{vehicle}/camera/frame``): an 84-byte binary header + JPEG.

All fields little-endian; the pose is the camera's, in the vehicle's local ENU frame (metres from
its origin; in SITL the disk centre's frame), orientation a unit quaternion (w, x, y, z) rotating
camera axes into ENU.

| bytes  | field            | type     | meaning                                              |
|--------|------------------|----------|------------------------------------------------------|
| 0–3    | magic            | ``CFRM`` |                                                      |
| 4–5    | version          | u16      | 1                                                    |
| 6–7    | header_len       | u16      | 84 for version 1                                     |
| 8–11   | seq              | u32      | frame counter (gaps are dropped frames)              |
| 12–19  | stamp_s          | f64      | capture time on the vehicle clock, ≥ 0               |
| 20–43  | east/north/up_m  | 3 × f64  | camera position, ENU, finite                         |
| 44–75  | qw, qx, qy, qz   | 4 × f64  | camera orientation, norm within 1e-3 of 1            |
| 76–77  | width_px         | u16      | in [1, 8192]; must match the JPEG's frame header     |
| 78–79  | height_px        | u16      | in [1, 8192]; must match the JPEG's frame header     |
| 80–83  | jpeg_len         | u32      | bytes of JPEG that follow; exactly the rest          |
| 84–    | jpeg             | JPEG     | ≤ 8 MiB                                              |
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from hil.link.fields import (
    MAX_DIM_PX, MAX_JPEG_BYTES, VERSION, PayloadError, as_float, as_int, check_jpeg, check_version,
)

_HEADER = struct.Struct("<4sHHId3d4dHHI")
_MAGIC = b"CFRM"
HEADER_BYTES = _HEADER.size  # 84


@dataclass(frozen=True)
class CameraFrame:
    seq: int
    stamp_s: float
    position_enu_m: tuple[float, float, float]
    orientation_wxyz: tuple[float, float, float, float]
    width_px: int
    height_px: int
    jpeg: bytes


def _checked(frame: CameraFrame) -> CameraFrame:
    as_int(frame.seq, "seq", 0, 2**32 - 1)
    as_float(frame.stamp_s, "stamp_s", 0.0)
    for name, values, n in (("position_enu_m", frame.position_enu_m, 3),
                            ("orientation_wxyz", frame.orientation_wxyz, 4)):
        if not isinstance(values, (tuple, list)) or len(values) != n:
            raise PayloadError(name, f"must hold {n} numbers")
        for i, v in enumerate(values):
            as_float(v, f"{name}[{i}]")
    norm = math.hypot(*(float(q) for q in frame.orientation_wxyz))   # no overflow for huge components
    if abs(norm - 1.0) > 1e-3:
        raise PayloadError("orientation_wxyz", f"must be a unit quaternion, norm is {norm:.6g}")
    as_int(frame.width_px, "width_px", 1, MAX_DIM_PX)
    as_int(frame.height_px, "height_px", 1, MAX_DIM_PX)
    check_jpeg(frame.jpeg, frame.width_px, frame.height_px, MAX_JPEG_BYTES)
    return frame


def encode_frame(frame: CameraFrame) -> bytes:
    _checked(frame)
    header = _HEADER.pack(_MAGIC, VERSION, _HEADER.size, frame.seq, frame.stamp_s,
                          *frame.position_enu_m, *frame.orientation_wxyz,
                          frame.width_px, frame.height_px, len(frame.jpeg))
    return header + bytes(frame.jpeg)


def decode_frame(data: bytes) -> CameraFrame:
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise PayloadError("payload", f"must be bytes, got {type(data).__name__}")
    data = bytes(data)
    if len(data) < _HEADER.size:
        raise PayloadError("payload", f"{len(data)} bytes, shorter than the {_HEADER.size}-byte header")
    if len(data) > _HEADER.size + MAX_JPEG_BYTES:
        raise PayloadError("payload", f"{len(data)} bytes, more than a frame may hold")
    (magic, version, header_len, seq, stamp_s, e, n, u, qw, qx, qy, qz,
     width_px, height_px, jpeg_len) = _HEADER.unpack_from(data)
    if magic != _MAGIC:
        raise PayloadError("magic", f"must be {_MAGIC!r}, got {magic!r}")
    check_version(version, VERSION)
    if header_len != _HEADER.size:
        raise PayloadError("header_len", f"must be {_HEADER.size} for version {VERSION}, got {header_len}")
    if jpeg_len != len(data) - _HEADER.size:
        raise PayloadError("jpeg_len", f"says {jpeg_len} bytes, {len(data) - _HEADER.size} follow")
    return _checked(CameraFrame(seq, stamp_s, (e, n, u), (qw, qx, qy, qz), width_px, height_px,
                                data[_HEADER.size:]))
