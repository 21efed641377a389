"""``curiosity camera --file``: a video made with OpenCV reaches the daemon's frame feed on
camera/frame (real process, real Zenoh peers on loopback), frames in order with their poses and
pixels; a missing or unreadable file is a clear error."""
import asyncio
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np

from hil.link.keys import VehicleKeys
from hil.link.session import open_listening_session
from hil.mission.feeds import FrameFeed
from hil.sim.camera import decode_jpeg
from perception.frames import FrameGeometry

EXE = str(Path(sys.executable).parent / "curiosity")
W, H, N = 748, 420, 12


def make_video(path: Path) -> list[np.ndarray]:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 20.0, (W, H))
    frames = []
    for i in range(N):
        rgb = np.zeros((H, W, 3), np.uint8)
        rgb[:, :, 0] = 20 * i                       # each frame its own red level
        cv2.rectangle(rgb, (300 + 5 * i, 150), (420 + 5 * i, 260), (0, 200, 0), -1)
        writer.write(np.ascontiguousarray(rgb[..., ::-1]))
        frames.append(rgb)
    writer.release()
    return frames


def test_a_video_file_reaches_the_daemons_frame_feed_with_poses(tmp_path):
    video = tmp_path / "flight.avi"
    frames = make_video(video)

    async def main(session, endpoint):
        got = []
        feed = FrameFeed(session, VehicleKeys("sitl").camera_frame, on_frame=got.append)
        proc = await asyncio.create_subprocess_exec(
            EXE, "camera", "--file", str(video), "--connect", endpoint, "--fixed-pose", "0,60,34.6,180,30",
            "--fps", "10", stderr=asyncio.subprocess.PIPE, stdout=asyncio.subprocess.PIPE)
        out, err = await asyncio.wait_for(proc.communicate(), 60)
        await asyncio.sleep(0.3)
        feed.close()
        return proc.returncode, out.decode() + err.decode(), got

    with open_listening_session() as (session, endpoint):
        rc, output, got = asyncio.run(main(session, endpoint))
    assert rc == 0, output
    assert f"{N} frames sent" in output
    # the first frame or two may go out before the Zenoh link is up; none after that is lost
    assert len(got) >= N - 2 and [f.seq for f in got] == list(range(N - len(got), N))
    stamps = [f.stamp_s for f in got]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))
    for f in got:
        assert (f.width_px, f.height_px) == (W, H) and f.position_enu_m == (0.0, 60.0, 34.6)
        assert abs(sum(q * q for q in f.orientation_wxyz) - 1.0) < 1e-9
        rgb = decode_jpeg(f.jpeg)
        sent = frames[f.seq]
        assert np.abs(rgb.astype(int) - sent.astype(int)).mean() < 4.0        # two JPEG passes
    view = FrameGeometry(W, H).view(decode_jpeg(got[-1].jpeg))
    assert view.shape == (84, 84, 3)


def test_a_missing_or_unreadable_file_is_a_clear_error(tmp_path):
    r = subprocess.run([EXE, "camera", "--file", str(tmp_path / "none.avi")], capture_output=True, text=True)
    assert r.returncode == 2 and "does not exist" in r.stderr
    bad = tmp_path / "bad.avi"
    bad.write_bytes(b"not a video at all" * 100)
    r = subprocess.run([EXE, "camera", "--file", str(bad)], capture_output=True, text=True)
    assert r.returncode == 2 and ("cannot open" in r.stderr or "gave no frame" in r.stderr), r.stderr
    r = subprocess.run([EXE, "camera", "--device", "/dev/video99"], capture_output=True, text=True)
    assert r.returncode == 2 and "does not exist" in r.stderr
