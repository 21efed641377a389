"""``curiosity camera --file``: a video made with OpenCV reaches the daemon's frame feed on
camera/frame (real process, real Zenoh peers on loopback), frames in order with their poses and
pixels; with ``--mavsdk`` the poses come from the SITL vehicle's telemetry (a second MAVLink peer
beside the companion port, over real UDP); a missing or unreadable file is a clear error."""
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


def test_with_mavsdk_the_poses_follow_the_sitl_vehicles_telemetry(tmp_path):
    """The camera joins the SITL vehicle as a second MAVLink peer (``udpout`` to the vehicle's own
    port, as a second companion process beside the daemon would through a MAVLink router); the
    vehicle sits at home, which is r_max due north of the disk origin (hil.sim.placement)."""
    import pytest

    from flight.geometry import DEFAULT_DISK
    from hil.demo import ManagedProcess, _free_udp_port

    video = tmp_path / "flight.avi"
    make_video(video)
    local, companion = _free_udp_port(), _free_udp_port()
    sitl = ManagedProcess("sitl", ["sitl", "--speed", "2", "--port", str(companion), "--local-port", str(local),
                                   "--status-every", "0"], tmp_path, ready="UDP")

    async def main(session, endpoint):
        got = []
        feed = FrameFeed(session, VehicleKeys("sitl").camera_frame, on_frame=got.append)
        proc = await asyncio.create_subprocess_exec(
            EXE, "camera", "--file", str(video), "--connect", endpoint, "--mavsdk", f"udpout://127.0.0.1:{local}",
            "--pitch-deg", "25", "--fps", "10", stderr=asyncio.subprocess.PIPE, stdout=asyncio.subprocess.PIPE)
        out, err = await asyncio.wait_for(proc.communicate(), 90)
        await asyncio.sleep(0.3)
        feed.close()
        return proc.returncode, out.decode() + err.decode(), got

    try:
        with open_listening_session() as (session, endpoint):
            rc, output, got = asyncio.run(main(session, endpoint))
    finally:
        sitl.stop()
    assert rc == 0, output
    assert len(got) >= N - 2, output
    stamps = [f.stamp_s for f in got]
    # the vehicle's clock, never going back; two frames sent back to back (the loop catching up
    # after a stall, as under a loaded test run) may carry the same telemetry time
    assert stamps[0] > 0 and all(b >= a for a, b in zip(stamps, stamps[1:]))
    assert stamps[-1] - stamps[0] == pytest.approx((len(got) - 1) * 0.1 * 2, rel=0.5)  # 10 fps at speed 2
    for f in got:
        east_m, north_m, up_m = f.position_enu_m
        assert abs(east_m) < 1.0 and abs(north_m - DEFAULT_DISK.r_max_m) < 1.0 and abs(up_m) < 1.0, f.position_enu_m
        w, x, y, z = f.orientation_wxyz
        assert abs(w * w + x * x + y * y + z * z - 1.0) < 1e-9
    assert got[0].orientation_wxyz != got[0].orientation_wxyz[:1] + (0.0, 0.0, 0.0)   # the mount's pitch is in it


def test_a_missing_or_unreadable_file_is_a_clear_error(tmp_path):
    r = subprocess.run([EXE, "camera", "--file", str(tmp_path / "none.avi")], capture_output=True, text=True)
    assert r.returncode == 2 and "does not exist" in r.stderr
    bad = tmp_path / "bad.avi"
    bad.write_bytes(b"not a video at all" * 100)
    r = subprocess.run([EXE, "camera", "--file", str(bad)], capture_output=True, text=True)
    assert r.returncode == 2 and ("cannot open" in r.stderr or "gave no frame" in r.stderr), r.stderr
    r = subprocess.run([EXE, "camera", "--device", "/dev/video99"], capture_output=True, text=True)
    assert r.returncode == 2 and "does not exist" in r.stderr
