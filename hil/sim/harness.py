"""The SITL harness: the simulated vehicle and its camera, on the vehicle's clock, over Zenoh.

:class:`SitlHarness` joins a ``flight.sitl`` :class:`SitlVehicle` (its own thread, MAVLink on UDP)
and a :class:`~hil.sim.camera.SitlCamera` of the scene ``generate_scene(scene_seed)``, placed by
:mod:`hil.sim.placement` (default: home is the outer orbit's α = 0). One Zenoh peer session
(``hil.link.session``: peer mode, multicast scouting off) carries, under ``curiosity/{vehicle}/``:

- ``camera/frame``: every camera tick's frame (``hil.link.frame``);
- ``sim/truth``: the subject's box in that frame, published just before it, same stamp
  (``hil.link.payloads.SimTruth``);
- ``sim/views`` (a queryable): the scene's disk views at 84 × 84 with their boxes, as the
  environment renders them (``hil.link.views``), rendered once at start-up.

**The camera thread** (``sitl-camera``) owns the renderer (``SceneRenderer`` is not
thread-safe): it renders the disk views first, and :meth:`SitlHarness.start` declares the
queryable and returns only once they are ready. Then tick ``n`` falls due at sim time
``n / rate`` with ``rate = CameraConfig.sim_rate_hz(speed)``; the thread polls the vehicle's clock,
reads its state when the tick is due, renders and publishes with ``seq = n`` and the state's
``t_s`` as the stamp. When a frame costs more than a tick, the ticks missed are skipped (the next
frame is the newest tick due), so ``seq`` gaps count dropped frames and stamps never fall behind
the clock. That rate keeps the frames to ``max_wall_hz`` per wall second on average while the
clock keeps its pace (a clock that slips only slows them); a clock that free-runs (speed inf)
says nothing about wall time, so there frames are also kept ``1 / max_wall_hz`` wall seconds
apart. (A gap enforced at a paced clock's own rate would lock each frame to the previous one's
lateness instead of to its tick.)

:meth:`SitlHarness.stop` stops the camera thread, undeclares, closes the session and stops the
vehicle, in that order; it is idempotent, and the context manager calls it.
"""
from __future__ import annotations

import contextlib
import logging
import math
import threading
import time
from dataclasses import dataclass, field

from flight.geometry import GeoOrigin
from hil.link.keys import DEFAULT_VEHICLE, VehicleKeys
from hil.link.payloads import encode_frame, encode_truth
from hil.link.session import LinkSecurity, open_session
from hil.link.views import SceneViews, encode_views
from hil.sim.camera import VIEW_PX, CameraConfig, SitlCamera
from hil.sim.placement import DiskPlacement

log = logging.getLogger("hil.sim")


@dataclass(frozen=True)
class HarnessConfig:
    """What the harness adds to the vehicle: the scene, the camera and the Zenoh endpoints."""

    scene_seed: int
    """The scene (``perception.world.generate_scene``); any seed, but never pick "good" ones from
    the evaluation range (``perception.world.seeds``)."""
    camera: CameraConfig = field(default_factory=CameraConfig)
    vehicle: str = DEFAULT_VEHICLE
    """The vehicle's name in the key expressions (``curiosity/{vehicle}/...``)."""
    listen: tuple[str, ...] = ()
    """Zenoh endpoints to listen on (at least one of listen and connect)."""
    connect: tuple[str, ...] = ()
    """Zenoh endpoints to connect to."""
    security: LinkSecurity | None = None
    """TLS identity and access rules of the vehicle side (``--keys``); None = an open link."""
    disk_origin: tuple[float, float, float] | None = None
    """(lat, lon, alt) of the scene's aim point; None = ``default_disk_origin`` of the vehicle's home."""
    start_timeout_s: float = 120.0
    """Wall seconds the disk views may take to render before :meth:`SitlHarness.start` gives up."""

    def __post_init__(self) -> None:
        if isinstance(self.scene_seed, bool) or not isinstance(self.scene_seed, int) or self.scene_seed < 0:
            raise ValueError(f"HarnessConfig.scene_seed must be a non-negative integer, got {self.scene_seed!r}")
        object.__setattr__(self, "listen", tuple(self.listen))
        object.__setattr__(self, "connect", tuple(self.connect))
        VehicleKeys(self.vehicle)    # a name that is not one key chunk raises, naming the vehicle
        if not self.listen and not self.connect:
            raise ValueError("HarnessConfig: give at least one Zenoh listen or connect endpoint")
        if self.disk_origin is not None:
            GeoOrigin(*self.disk_origin)


@dataclass
class CameraStats:
    """What the camera thread has done so far (read from any thread; updated by the camera's)."""

    frames: int = 0
    """Frames published."""
    skipped: int = 0
    """Ticks skipped because a frame took longer than a tick (the ``seq`` gaps)."""
    failed: int = 0
    """Ticks whose frame could not be made (logged)."""
    last_stamp_s: float = math.nan
    sim_rate_hz: float = math.nan


class SitlHarness:
    """A SITL vehicle with a camera on Zenoh; :meth:`start`, then :meth:`stop` (or ``with``)."""

    def __init__(self, cfg: HarnessConfig, vehicle) -> None:
        from perception.world import generate_scene
        self.cfg = cfg
        self.vehicle = vehicle
        self.keys = VehicleKeys(cfg.vehicle)
        self.scene = generate_scene(cfg.scene_seed)
        home = vehicle.home
        self.placement = (DiskPlacement.default(*home, self.scene.disk) if cfg.disk_origin is None
                          else DiskPlacement(GeoOrigin(*cfg.disk_origin), GeoOrigin(*home)))
        speed = vehicle.cfg.clock.speed
        self.stats = CameraStats(sim_rate_hz=cfg.camera.sim_rate_hz(speed))
        self._min_wall_gap_s = 0.0 if math.isfinite(speed) else 1.0 / cfg.camera.max_wall_hz
        self._views_payload: bytes | None = None
        self._ready = threading.Event()
        self._stop = threading.Event()
        self._error: BaseException | None = None
        self._thread: threading.Thread | None = None
        self._stack = contextlib.ExitStack()
        self._stopped = False
        self.camera_paused = threading.Event()
        """Set: the camera publishes nothing, as a stalled camera (``curiosity sitl``: SIGUSR1 toggles it)."""

    # ------------------------------------------------------------------ life cycle
    def start(self) -> "SitlHarness":
        """Open the session, start the vehicle and the camera; return once ``sim/views`` is answered."""
        try:
            session = self._stack.enter_context(open_session(self.cfg.listen, self.cfg.connect, self.cfg.security))
            self._frame_pub = session.declare_publisher(self.keys.camera_frame)
            self._truth_pub = session.declare_publisher(self.keys.sim_truth)
            self._stack.callback(self._frame_pub.undeclare)
            self._stack.callback(self._truth_pub.undeclare)
            self.vehicle.start()
            self._thread = threading.Thread(target=self._camera_main, name="sitl-camera", daemon=True)
            self._thread.start()
            if not self._ready.wait(self.cfg.start_timeout_s):
                raise TimeoutError(f"the disk views of scene {self.cfg.scene_seed} took more than "
                                   f"{self.cfg.start_timeout_s:g} s to render")
            if self._error is not None:
                raise RuntimeError(f"the SITL camera could not start: {self._error}") from self._error
            queryable = session.declare_queryable(self.keys.sim_views, self._on_views_query)
            self._stack.callback(queryable.undeclare)
        except BaseException:
            self.stop()
            raise
        return self

    def stop(self) -> None:
        """Stop the camera thread, undeclare, close the session, stop the vehicle (idempotent)."""
        if self._stopped:
            return
        self._stopped = True
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=10.0)
        try:
            self._stack.close()           # undeclare (last declared first), then close the session
        finally:
            self.vehicle.stop()

    def __enter__(self) -> "SitlHarness":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    @property
    def running(self) -> bool:
        """True while the camera thread runs."""
        return self._thread is not None and self._thread.is_alive()

    # ------------------------------------------------------------------ Zenoh
    def _on_views_query(self, query) -> None:
        query.reply(self.keys.sim_views, self._views_payload)

    # ------------------------------------------------------------------ the camera thread
    def _camera_main(self) -> None:
        from perception.world.render import SceneRenderer
        try:
            renderer = SceneRenderer(sizes=(VIEW_PX,))
        except BaseException as exc:
            self._error = exc
            self._ready.set()
            return
        try:
            try:
                dv = renderer.render_disk(self.scene)[VIEW_PX]
                self._views_payload = encode_views(SceneViews(self.cfg.scene_seed, dv.rgb, dv.box, dv.visible))
                camera = SitlCamera(self.scene, self.placement, renderer, self.cfg.camera)
                camera.capture(self.vehicle.state, 0)     # the first frame of a size costs ~0.5 s: not a tick's
            except BaseException as exc:
                self._error = exc
                return
            finally:
                self._ready.set()
            try:
                self._tick_loop(camera)
            except Exception as exc:     # a fault outside a frame: no more frames, and say why
                self._error = exc
                log.exception("SITL camera: the camera thread stopped")
        finally:
            renderer.close()

    def _tick_loop(self, camera: SitlCamera) -> None:
        vehicle, stats = self.vehicle, self.stats
        period_s = 1.0 / stats.sim_rate_hz
        speed = vehicle.cfg.clock.speed
        tick = math.ceil(vehicle.t_s / period_s - 1e-9)
        last_wall = -math.inf
        while not self._stop.is_set():
            if self.camera_paused.is_set():      # a stalled camera (fault tests): no frames, ticks pass
                self._stop.wait(0.02)
                tick = max(tick, math.floor(vehicle.t_s / period_s + 1e-9) + 1)
                continue
            due_s = tick * period_s
            now_s = vehicle.t_s
            if now_s < due_s - 1e-9:
                wait = (due_s - now_s) / speed if math.isfinite(speed) else 0.0
                self._stop.wait(min(max(wait, 0.0005), 0.02))
                continue
            gap = last_wall + self._min_wall_gap_s - time.monotonic()
            if gap > 0:
                self._stop.wait(gap)
                continue
            last_wall = time.monotonic()
            self._publish(camera, tick)
            newest = math.floor(vehicle.t_s / period_s + 1e-9)     # the newest tick due by now
            stats.skipped += max(0, newest - tick - 1)
            tick = max(tick + 1, newest)

    def _publish(self, camera: SitlCamera, seq: int) -> None:
        try:
            shot = camera.capture(self.vehicle.state, seq)
            truth, frame = encode_truth(shot.truth), encode_frame(shot.frame)
        except Exception:
            self.stats.failed += 1
            if self.stats.failed == 1:
                log.exception("SITL camera: frame %d failed (further failures are only counted)", seq)
            return
        self._truth_pub.put(truth)
        self._frame_pub.put(frame)
        self.stats.frames += 1
        self.stats.last_stamp_s = shot.frame.stamp_s
