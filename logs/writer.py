"""``MissionLog``: the MCAP file of one mission, written so that a crash loses at most a second.

    with MissionLog("mission.mcap", metadata={"config": cfg_dict, "seeds": {"scene": 7}}) as log:
        log.camera_image(t_ns, jpeg_bytes)
        log.policy_step(t_ns, index=0, action=2, t_i_s=3.9, t_model_s=3.63, ...)

Every method takes ``t_ns`` first, the vehicle clock in nanoseconds, which becomes the message's
log and publish time and its ``timestamp``; the other arguments are keyword-only, with units in
their names. The message is built and checked by ``logs.records`` (bad values raise ValueError
naming the field) before anything reaches the file. The channels and their schemas are those of
``logs.schemas.CHANNELS``; the fields of each message are tabled in ``logs.records``.

Durability. Messages go into an MCAP chunk (zstd) held in memory; a background thread closes
the chunk in progress and hands it to the operating system every ``flush_period_s`` (0.5 s by
default, at most 1 s), then fsyncs the file (``fsync=True``) so that a power cut loses no more
than a process kill does. A chunk is written as one whole record, so a file cut short by SIGKILL
ends with complete chunks (or one partial chunk after them) and a stream read
(``mcap.reader.NonSeekingReader`` or ``logs.reader.read_log``) recovers everything up to the
last chunk closed. ``close()`` (or leaving the ``with`` block) writes the summary and footer,
after which any MCAP reader can seek in the file.

Live view: with ``mirror=logs.live.LiveView(port)`` every message written is also published, as
the same JSON, on a Foxglove WebSocket server (``curiosity fly --foxglove-port``).

Thread safety: the methods may be called from any one thread (the daemon's event loop) while
the flush thread runs; a lock serialises the two. A write error in the flush thread is raised
by the next call.
"""
from __future__ import annotations

import json
import os
import threading
from collections.abc import Mapping
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer

from logs import records
from logs.schemas import CHANNELS, SCHEMA_VERSION

MAX_FLUSH_PERIOD_S = 1.0
"""DESIGN §5: flushed at least once a second."""


def installed_versions(*names: str) -> dict[str, str]:
    """The installed version of each distribution ("not installed" if absent), for metadata."""
    out = {}
    for name in names:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "not installed"
    return out


def _metadata_values(name: str, values: Mapping) -> dict[str, str]:
    """MCAP metadata is str -> str: strings stay, anything else is written as JSON."""
    if not isinstance(values, Mapping):
        raise ValueError(f"metadata {name!r} must be a mapping, got {type(values).__name__}")
    out = {}
    for key, value in values.items():
        if not isinstance(key, str) or not key:
            raise ValueError(f"metadata {name!r} has a key that is not a non-empty string: {key!r}")
        try:
            out[key] = value if isinstance(value, str) else json.dumps(value, sort_keys=True, allow_nan=False)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"metadata {name}[{key!r}] cannot be written as JSON: {exc}") from exc
    return out


class MissionLog:
    """One mission's MCAP log (see the module docstring). A context manager."""

    def __init__(self, path: str | Path, *, metadata: Mapping[str, Mapping] | None = None,
                 flush_period_s: float = 0.5, fsync: bool = True, overwrite: bool = False,
                 chunk_size_bytes: int = 4 << 20, mirror=None) -> None:
        records.check_real("flush_period_s", flush_period_s, lo=0.0, hi=MAX_FLUSH_PERIOD_S)
        if flush_period_s <= 0:
            raise ValueError(f"flush_period_s must be positive, got {flush_period_s!r}")
        for name, values in (metadata or {}).items():
            _metadata_values(name, values)            # check everything before creating the file
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb" if overwrite else "xb")
        self._fsync = fsync
        self._writer = Writer(self._file, chunk_size=chunk_size_bytes, compression=CompressionType.ZSTD)
        self._writer.start(library=f"curiosity.logs (schema {SCHEMA_VERSION}); {LIBRARY_IDENTIFIER}")
        self._channel_ids = {}
        for spec in CHANNELS.values():
            schema_id = self._writer.register_schema(spec.schema_name, "jsonschema",
                                                     json.dumps(spec.schema).encode())
            self._channel_ids[spec.topic] = self._writer.register_channel(spec.topic, "json", schema_id)
        self.counts = {topic: 0 for topic in CHANNELS}
        """Messages written so far, by topic."""
        self._mirror = mirror
        """Also given every message written (``publish(topic, t_ns, data)``): ``logs.live.LiveView``."""
        self._lock = threading.Lock()
        self._dirty = False
        self._closed = False
        self._error: BaseException | None = None
        self.write_metadata("curiosity.log", {"schema_version": str(SCHEMA_VERSION),
                                              "clock": "vehicle clock, ns (log_time = publish_time)",
                                              "flush_period_s": str(flush_period_s)})
        for name, values in (metadata or {}).items():
            self.write_metadata(name, values)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._flush_loop, args=(flush_period_s,),
                                        name="mcap-flush", daemon=True)
        self._thread.start()

    # --- file I/O ---------------------------------------------------------------------------------

    def _flush_loop(self, period_s: float) -> None:
        while not self._stop.wait(period_s):
            try:
                self.flush()
            except BaseException as exc:            # kept, and raised by the caller's next write
                self._error = exc
                return

    def _check_open(self) -> None:
        if self._error is not None:
            raise OSError(f"writing {self.path} failed: {self._error}") from self._error
        if self._closed:
            raise RuntimeError(f"MissionLog {self.path} is closed")

    def _write(self, topic: str, t_ns: int, message: dict) -> None:
        data = json.dumps(message, separators=(",", ":"), allow_nan=False).encode()
        with self._lock:
            self._check_open()
            self._writer.add_message(self._channel_ids[topic], log_time=t_ns, publish_time=t_ns,
                                     data=data, sequence=self.counts[topic])
            self.counts[topic] += 1
            self._dirty = True
        if self._mirror is not None:
            self._mirror.publish(topic, t_ns, data)

    def flush(self) -> None:
        """Close the chunk in progress and hand it to the OS (and the disk, with ``fsync``)."""
        with self._lock:
            if self._closed or not self._dirty:
                return
            self._writer.flush()
            self._dirty = False
        if self._fsync:
            os.fsync(self._file.fileno())

    def close(self) -> None:
        """Write the last chunk, the summary and the footer; idempotent."""
        if self._closed:
            return
        self._stop.set()
        self._thread.join()
        with self._lock:
            self._closed = True
            try:
                self._writer.finish()
                self._file.flush()
                if self._fsync:
                    os.fsync(self._file.fileno())
            finally:
                self._file.close()

    def __enter__(self) -> MissionLog:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def bytes_written(self) -> int:
        """Bytes handed to the file so far (the chunk in progress not included)."""
        return self.path.stat().st_size

    def write_metadata(self, name: str, values: Mapping) -> None:
        """A named metadata record (config, seeds, versions): values that are not str become JSON."""
        records.check_text("metadata name", name)
        data = _metadata_values(name, values)
        with self._lock:
            self._check_open()
            self._writer.add_metadata(name, data)
            self._file.flush()                      # in the OS now; fsynced by the next flush
            self._dirty = True

    # --- channels ---------------------------------------------------------------------------------

    def camera_image(self, t_ns: int, *, jpeg: bytes, frame_id: str = "camera") -> None:
        """``/camera/image``: one JPEG frame."""
        self._write("/camera/image", t_ns, records.image(t_ns, jpeg, frame_id))

    def camera_annotations(self, t_ns: int, *, truth_box_px=None, tracked_box_px=None,
                           detection_boxes_px=(), detection_confidences=()) -> None:
        """``/camera/annotations``: boxes over the frame of the same ``t_ns``."""
        self._write("/camera/annotations", t_ns, records.annotations(
            t_ns, truth_box_px, tracked_box_px, detection_boxes_px, detection_confidences))

    def vehicle_location(self, t_ns: int, *, lat_deg: float, lon_deg: float, alt_m: float,
                         heading_deg: float | None = None, position_covariance_m2=None,
                         frame_id: str = "vehicle") -> None:
        """``/vehicle/location``: WGS84 fix; heading clockwise from north; covariance 3×3 ENU, m²."""
        self._write("/vehicle/location", t_ns, records.location(
            t_ns, lat_deg, lon_deg, alt_m, heading_deg, position_covariance_m2, frame_id))

    def transform(self, t_ns: int, *, parent_frame: str, child_frame: str, translation_m,
                  rotation_xyzw) -> None:
        """``/tf``: the child frame's pose in the parent frame (metres, unit quaternion x,y,z,w)."""
        self._write("/tf", t_ns, records.transform(t_ns, parent_frame, child_frame, translation_m,
                                                   rotation_xyzw))

    def policy_step(self, t_ns: int, *, index: int, action: int, t_i_s: float, t_model_s: float,
                    t_elapsed_s: float, ap: float, p0: float, reward: Mapping, clicks: int,
                    orbit: int, angle: int, q_values=None, t_parts_s=None) -> None:
        """``/policy/step``: one action-step; ``reward`` holds r_l, r_behave, r_time, r_n, reward
        and optionally win (``policy.reward.RewardTerms.as_dict()``); ``t_parts_s`` optionally
        where t_i went (``records.STEP_PARTS``: frame_wait, decide, act, vehicle seconds)."""
        records.check_t_ns("t_ns", t_ns)
        self._write("/policy/step", t_ns, records.policy_step(
            index, action, t_i_s, t_model_s, t_elapsed_s, ap, p0, reward, clicks, orbit, angle, q_values, t_parts_s))

    def annotation_request(self, t_ns: int, *, request_id: str, deadline_ns: int,
                           frame_t_ns: int | None = None, operators=()) -> None:
        """``/annotation/request``: a request sent to the operators online."""
        self._write("/annotation/request", t_ns, records.annotation_request(
            t_ns, request_id, deadline_ns, frame_t_ns, operators))

    def annotation_reply(self, t_ns: int, *, request_id: str | None, operator: str, status: str,
                         box_px=None, no_target: bool = False, reason: str | None = None,
                         raw: str | None = None) -> None:
        """``/annotation/reply``: a reply received, ``status`` "accepted" or "rejected" (+ reason)."""
        self._write("/annotation/reply", t_ns, records.annotation_reply(
            t_ns, request_id, operator, status, box_px, no_target, reason, raw))

    def log(self, t_ns: int, message: str, *, level: str = "info", name: str = "curiosity",
            file: str = "", line: int = 0) -> None:
        """``/log``: one text line; level debug, info, warning, error or fatal."""
        self._write("/log", t_ns, records.log_line(t_ns, message, level, name, file, line))
