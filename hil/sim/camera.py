"""The SITL camera: what the vehicle's camera sees of the scene, as the daemon receives it.

One frame from the scene, its placement (:mod:`hil.sim.placement`) and a vehicle state (anything
with ``t_s`` and home-relative ``north_m``, ``east_m``, ``up_m``, as ``flight.sitl``'s
``VehicleState``):

1. **pose**: an ideal gimbal at the vehicle's position (no lever arm) aimed at the aim point, the
   disk frame's origin, whatever the vehicle's attitude: ``flight.geometry.look_at_pose``. A
   vehicle at a grid point therefore has exactly that grid view's pose (``grid_pose`` is the same
   call).
2. **render**: ``SceneRenderer.render_camera`` at ``width × height``, the vertical field of view the
   disk's ``fov_deg``: the frame's centre square is the environment's square view, and its
   default height, 5 × 84, makes the trainee's 84 × 84 view (``perception.frames.FrameGeometry``)
   sample exactly the rays of the environment's direct 84 × 84 render; with
   ``match_view_texture`` the ground's texture is filtered as in that render too, so the view's
   pixels are the direct render's (before the JPEG).
3. **truth**: the environment's ground truth for the trainee's view of this frame, in frame
   pixels. With the default height the view's pixels are frame pixels (the centre of each 5 × 5
   block of the centre square) on exactly the direct 84 × 84 render's rays, so the view's mask is
   those pixels of the frame's mask; the subject is visible when it has at least
   ``truth.min_visible_px(84)`` (18) of them, and its box is their pixel-edge bounds
   (``perception.world.truth``) mapped to the frame (``FrameGeometry.box_to_frame``: whole 5 × 5
   blocks). So flag and box are the direct render's, up to an edge pixel: a thin part of the
   subject that falls between the view's rays, or the part of it in the frame's side wings,
   is no more in the truth than in what the trainee sees. For other heights the subject's pixels
   in the centre square count ``(84 / H)²`` each and the box bounds them. Not visible: None
   ("no target").
4. **payloads**: the JPEG (OpenCV, ``jpeg_quality``, ``jpeg_chroma``), a
   ``hil.link.frame.CameraFrame`` (``seq``, ``stamp_s`` = the state's vehicle-clock time, the
   camera's position in the disk frame, and its orientation: camera axes x right, y down,
   z forward (OpenCV's) into ENU as a unit quaternion w, x, y, z) and a
   ``hil.link.payloads.SimTruth`` with the same stamp.

The camera renders through the :class:`SceneRenderer` it is given, so it runs on that renderer's
thread (the renderer is not thread-safe); everything else here is pure.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from flight.geometry import CameraPose, look_at_pose
from hil.link.fields import Box
from hil.link.frame import CameraFrame
from hil.link.payloads import SimTruth
from hil.sim.placement import DiskPlacement
from perception.frames import FrameGeometry
from perception.world import TRAINEE_SIZE, truth
from perception.world.camera import camera_axes
from perception.world.render import SceneRenderer
from perception.world.scene import Scene

VIEW_PX = TRAINEE_SIZE
"""The trainee's view size, 84 (the environment's renders)."""
_CHROMA = {"420": cv2.IMWRITE_JPEG_SAMPLING_FACTOR_420, "444": cv2.IMWRITE_JPEG_SAMPLING_FACTOR_444}


@dataclass(frozen=True)
class CameraConfig:
    """The SITL camera's frame size, rate and encoding."""

    width_px: int = 748
    """Frame width: about 16:9 (the GoPro Hero 4's video aspect; 420 · 16/9 = 746.7), taken to
    748 so that ``width − height`` is even and the centre square starts on a whole pixel."""
    height_px: int = 420
    """Frame height: 5 × 84, an odd multiple of the trainee's view, so that the view takes the
    centre pixel of each 5 × 5 block, on exactly the direct render's rays (``FrameGeometry``)."""
    rate_hz: float = 10.0
    """Frames per second of **sim** time (ours: the tracker follows the frames during a move, and
    at platform A's 2.5 m/s a frame every 0.25 m is plenty)."""
    max_wall_hz: float = 8.0
    """Cap on frames per **wall** second: at speed K (K sim seconds per wall second) the sim-time
    rate is ``min(rate_hz, max_wall_hz / K)`` (ours: a frame costs ~50–100 ms of one core in
    Mesa's software renderer, measured; 8 a second leaves the 2-core SITL host room for the
    vehicle and the daemon)."""
    match_view_texture: bool = True
    """Filter the ground's texture as the trainee's 84 × 84 render does (a mipmap bias of
    ``log2(height / 84)``, see ``perception.world.render``), so that the view equals the direct
    render to ~0.01–0.05 grey levels instead of 0.34 on average and up to 2.6 (measured); False
    gives the frame the ground detail a real camera of this height would see."""
    jpeg_quality: int = 95
    """OpenCV JPEG quality, 1–100 (ours, measured: docs/BENCHMARKS.md, "SITL camera against direct
    renders"; at 95 with full chroma the trainee's P_0 and AP after 10 rounds on the frames stay
    within 0.03 of the direct renders' on each of 10 validation scenes, at 90 with OpenCV's 4:2:0
    within 0.05 and 0.09; ~58 KB a frame)."""
    jpeg_chroma: str = "444"
    """JPEG chroma sampling: "444" (full-resolution colour, ours: OpenCV's default 4:2:0 halves the
    colour's resolution, and the view's 5 × 5 block centres see it) or "420"."""

    def __post_init__(self) -> None:
        for name in ("width_px", "height_px", "jpeg_quality"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int):
                raise ValueError(f"CameraConfig.{name} must be an integer, got {value!r}")
        if not VIEW_PX <= self.height_px <= self.width_px:
            raise ValueError(f"CameraConfig: the frame must be at least {VIEW_PX} px tall and at least as wide "
                             f"as tall, got {self.width_px}x{self.height_px}")
        if (self.width_px - self.height_px) % 2:
            raise ValueError(f"CameraConfig: width − height must be even (a centred square), got "
                             f"{self.width_px}x{self.height_px}")
        for name in ("rate_hz", "max_wall_hz"):
            value = getattr(self, name)
            number = isinstance(value, (int, float)) and not isinstance(value, bool)
            if not (number and math.isfinite(value) and value > 0):
                raise ValueError(f"CameraConfig.{name} must be a positive number, got {value!r}")
        if not isinstance(self.match_view_texture, bool):
            raise ValueError(f"CameraConfig.match_view_texture must be True or False, got {self.match_view_texture!r}")
        if not 1 <= self.jpeg_quality <= 100:
            raise ValueError(f"CameraConfig.jpeg_quality must be in 1..100, got {self.jpeg_quality}")
        if self.jpeg_chroma not in _CHROMA:
            raise ValueError(f"CameraConfig.jpeg_chroma must be one of {sorted(_CHROMA)}, got {self.jpeg_chroma!r}")

    @property
    def geometry(self) -> FrameGeometry:
        """The frame's centre square brought down to the trainee's view."""
        return FrameGeometry(self.width_px, self.height_px, VIEW_PX)

    @property
    def texture_lod_bias(self) -> float:
        """The ground texture's mipmap bias for ``render_camera`` (0 unless ``match_view_texture``)."""
        return math.log2(self.height_px / VIEW_PX) if self.match_view_texture else 0.0

    def sim_rate_hz(self, speed: float) -> float:
        """Frames per sim second at speed factor ``speed``: ``min(rate_hz, max_wall_hz / speed)``
        (``rate_hz`` when the clock free-runs, ``speed = inf``: the harness then caps wall time)."""
        if not speed > 0:
            raise ValueError(f"speed factor must be positive, got {speed}")
        return self.rate_hz if math.isinf(speed) else min(self.rate_hz, self.max_wall_hz / speed)


@dataclass(frozen=True, eq=False)
class Shot:
    """One camera frame with what it was made from."""

    frame: CameraFrame
    truth: SimTruth
    pose: CameraPose
    rgb: np.ndarray
    """uint8 [H, W, 3], before JPEG."""
    mask: np.ndarray
    """uint8 [H, W] instance ids (``Scene.instance_ids``)."""
    view_px: int
    """The subject's pixels in the trainee's view (the visibility count, see the module docstring)."""


def orientation_wxyz(pose: CameraPose) -> tuple[float, float, float, float]:
    """The unit quaternion (w, x, y, z) rotating camera axes (x right, y down, z forward) into ENU."""
    import mujoco
    _, forward, up, right = camera_axes(pose)
    rot = np.column_stack([right, -up, forward])     # columns: the camera axes in ENU
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, rot.reshape(-1))
    q /= np.linalg.norm(q)
    return float(q[0]), float(q[1]), float(q[2]), float(q[3])


def view_truth(mask: np.ndarray, geometry: FrameGeometry, instance_id: int) -> tuple[np.ndarray | None, int]:
    """The instance's box in frame pixels (None if it has no pixel) and its pixel count, both as
    the trainee's view sees it (module docstring, step 3)."""
    square = mask[:, geometry.x0_px:geometry.x0_px + geometry.height_px]
    m = geometry.decimation
    if m is not None:
        half = (m - 1) // 2
        box, count = truth.instance_boxes(square[None, half::m, half::m], instance_id)
        count = int(count[0])
        return (geometry.box_to_frame(box[0]) if count else None), count
    box, count = truth.instance_boxes(square[None], instance_id)
    if not count[0]:
        return None, 0
    shifted = box[0].astype(np.float64) + [geometry.x0_px, 0, geometry.x0_px, 0]
    return shifted, int(round(count[0] * geometry.scale ** 2))


def frame_truth(mask: np.ndarray, geometry: FrameGeometry, instance_id: int,
                min_view_px: int) -> tuple[Box | None, int]:
    """The subject's frame box, None unless it has ``min_view_px`` pixels in the view, and that count."""
    box, count = view_truth(mask, geometry, instance_id)
    if box is None or count < min_view_px:
        return None, count
    return Box(*(float(v) for v in box)), count


def encode_jpeg(rgb: np.ndarray, quality: int, chroma: str = "444") -> bytes:
    """JPEG bytes of an RGB uint8 image (OpenCV; ``chroma`` "420" or "444", see :class:`CameraConfig`)."""
    params = [cv2.IMWRITE_JPEG_QUALITY, int(quality), cv2.IMWRITE_JPEG_SAMPLING_FACTOR, _CHROMA[chroma]]
    ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(rgb[..., ::-1]), params)
    if not ok:
        raise RuntimeError("OpenCV could not encode the frame as JPEG")
    return buf.tobytes()


def decode_jpeg(jpeg: bytes) -> np.ndarray:
    """The RGB uint8 [H, W, 3] image of JPEG bytes (OpenCV); ValueError if they do not decode."""
    bgr = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
    if bgr is None:
        raise ValueError("the JPEG does not decode")
    return np.ascontiguousarray(bgr[..., ::-1])


class SitlCamera:
    """Frames of ``scene`` from vehicle states (see the module docstring)."""

    def __init__(self, scene: Scene, placement: DiskPlacement, renderer: SceneRenderer,
                 cfg: CameraConfig | None = None) -> None:
        self.scene = scene
        self.placement = placement
        self.renderer = renderer
        self.cfg = cfg = cfg or CameraConfig()
        self.geometry = cfg.geometry
        self.subject_id = scene.instance_ids()["subject"][0]
        rc = renderer.config
        self.min_view_px = truth.min_visible_px(VIEW_PX, rc.min_visible_area_frac, rc.min_visible_floor_px)

    def pose_of(self, state) -> CameraPose:
        """The camera pose at a vehicle state's position, aimed at the aim point."""
        e, n, u = self.placement.disk_enu_m(state.north_m, state.east_m, state.up_m)
        return look_at_pose(float(e), float(n), float(u))

    def capture(self, state, seq: int) -> Shot:
        """Frame number ``seq`` at a vehicle state, stamped with the state's ``t_s``."""
        return self.shot(self.pose_of(state), seq, float(state.t_s))

    def shot(self, pose: CameraPose, seq: int, stamp_s: float) -> Shot:
        """Frame number ``seq`` from ``pose`` (disk frame), stamped ``stamp_s`` (vehicle clock)."""
        cfg = self.cfg
        rgb, mask = self.renderer.render_camera(self.scene, pose, cfg.width_px, cfg.height_px, cfg.texture_lod_bias)
        box, count = frame_truth(mask, self.geometry, self.subject_id, self.min_view_px)
        frame = CameraFrame(seq=int(seq), stamp_s=stamp_s, position_enu_m=tuple(float(v) for v in pose.position_enu_m),
                            orientation_wxyz=orientation_wxyz(pose), width_px=cfg.width_px,
                            height_px=cfg.height_px, jpeg=encode_jpeg(rgb, cfg.jpeg_quality, cfg.jpeg_chroma))
        return Shot(frame, SimTruth(stamp_s, cfg.width_px, cfg.height_px, box), pose, rgb, mask, count)
