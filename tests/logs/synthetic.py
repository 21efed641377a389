"""A small synthetic mission for the log tests: what is written, kept to compare with what is read."""
from __future__ import annotations

import cv2
import numpy as np

from logs.writer import MissionLog

REWARD = {"r_l": 0.5, "r_behave": 0.0, "r_time": -0.29, "r_n": -0.145, "reward": 0.1775, "win": False}

# index, action, t_i_s, t_model_s, t_elapsed_s, ap, clicks, orbit, angle (by hand: see test_summary)
STEPS = [
    (0, 2, 4.0, 3.6, 4.0, 0.20, 0, 5, 1),
    (1, 1, 1.5, 1.205, 5.5, 0.30, 1, 5, 1),
    (2, 1, 1.3, 1.205, 6.8, 0.35, 2, 5, 1),
    (3, 0, 0.4, 0.305, 7.2, 0.40, 2, 5, 1),
    (4, 2, 4.4, 3.6, 11.6, 0.50, 2, 5, 2),
]
P0 = 0.1
META = {"config": {"platform": "A", "mission_s": 300, "speed": 1.0},
        "seeds": {"scene": 7, "policy": 11},
        "versions": {"curiosity": "0.1.0", "mcap": "1.6.0"}}


def jpeg(seed: int = 0, size=(36, 64)) -> bytes:
    rgb = np.random.default_rng(seed).integers(0, 256, size=(*size, 3), dtype=np.uint8)
    ok, buf = cv2.imencode(".jpg", rgb)
    assert ok
    return buf.tobytes()


def step_kwargs(row) -> dict:
    index, action, t_i, t_model, t_elapsed, ap, clicks, orbit, angle = row
    return dict(index=index, action=action, t_i_s=t_i, t_model_s=t_model, t_elapsed_s=t_elapsed,
                ap=ap, p0=P0, reward=REWARD, clicks=clicks, orbit=orbit, angle=angle,
                q_values=[0.1 * k + index for k in range(6)] if index % 2 == 0 else None)


def t_ns(row) -> int:
    """The step's time on the vehicle clock: 1 s after boot plus its t_elapsed_s."""
    return 1_000_000_000 + round(row[4] * 1e9)


def write_mission(path, steps=STEPS, **kwargs) -> dict:
    """Write one message on every channel per step; return what was written, by topic."""
    written = {}
    with MissionLog(path, metadata=META, **kwargs) as log:
        for row in steps:
            i, t = row[0], t_ns(row)
            frame = jpeg(i)
            log.camera_image(t, jpeg=frame)
            log.camera_annotations(t, truth_box_px=[10, 5, 30, 25], tracked_box_px=[11, 6, 29, 24] if i else None,
                                   detection_boxes_px=[[12, 7, 28, 26], [40, 1, 50, 9]][: i % 3],
                                   detection_confidences=[0.9, 0.35][: i % 3])
            log.vehicle_location(t, lat_deg=47.397742 + 1e-5 * i, lon_deg=8.545594, alt_m=518.0 + i,
                                 heading_deg=90.0 + i)
            log.transform(t, parent_frame="enu", child_frame="base_link", translation_m=[i, 2.0 * i, 30.0],
                          rotation_xyzw=[0.0, 0.0, 0.0, 1.0])
            log.policy_step(t, **step_kwargs(row))
            if row[1] == 1:
                log.annotation_request(t - 10, request_id=f"r{i}", deadline_ns=t + 5_000_000_000,
                                       frame_t_ns=t - 20, operators=["auto"])
                log.annotation_reply(t, request_id=f"r{i}", operator="auto", status="accepted",
                                     box_px=[10, 5, 30, 25])
            log.log(t, f"step {i}", level="info")
            written.setdefault("frames", []).append(frame)
        log.annotation_reply(t_ns(steps[-1]) + 1, request_id="nope", operator="auto", status="rejected",
                             reason="unknown request id", raw='{"id": "nope"}')
    return written


def readable_messages(path) -> list[tuple[str, int, bytes]]:
    """(topic, log_time, data) of every message a stream read gets before the file ends or breaks,
    with the mcap library's NonSeekingReader (a log without footer ends in an error)."""
    from mcap.reader import NonSeekingReader

    out = []
    with open(path, "rb") as f:
        try:
            for _, channel, message in NonSeekingReader(f).iter_messages(log_time_order=False):
                out.append((channel.topic, message.log_time, message.data))
        except Exception:
            pass
    return out
