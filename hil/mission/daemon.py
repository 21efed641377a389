"""The flight daemon (``curiosity fly``): DESIGN §4's loop around :class:`hil.mission.step.MissionStepper`.

:func:`hil.mission.fly.fly` builds it from a config and runs one mission; what it leaves is a
:class:`hil.mission.result.MissionResult`; the views it scores on come from :mod:`hil.mission.views`.

Tasks, each named: MAVSDK's telemetry streams (``vehicle.telemetry.*``, owned by
:class:`flight.vehicle.Vehicle`); the camera feed and the truth feed (Zenoh callbacks handed to
the loop, :mod:`hil.mission.feeds`); operator presence (:class:`hil.link.operator_link.OperatorLink`);
``mission.log.vehicle`` (the vehicle's location, twice a second); ``mission.decisions`` (this
module's step loop). The trainee and the tracker compute on two one-thread executors, so a
training round, a tracker update and the flight overlap and never block the loop; the MCAP log is
written on a third (:class:`BackgroundLog`), each message through :class:`hil.mission.journal.Journal`.

**A mission.** Query the scene's disk views (SITL: ``sim/views``) and score the base trainee on
them (P_0); wait up to ``operator_wait_s`` for an operator; arm, take off to the disk height over
home, face the centre from the start point; then steps until the mission time (the sum of the
steps' times) is spent or, in SITL, AP wins; then return and land. Each step takes the newest
frame and the pose snapped to the grid, decides, and carries the command out with real timing:
a training round runs in the executor and, on platform A or B, is padded on the vehicle clock to
the profile's t_train; a move flies ``goto_grid`` while the round runs and the tracker follows the
frames that arrive; a request publishes the frame and awaits the first valid reply (deadline in
vehicle seconds, turned into wall seconds by the measured clock rate). ``t_i`` is the vehicle
clock from the daemon being free for the step (after a move, that includes waiting for a frame
taken at the new grid point) to the command's end; the AP scoring after a step that trained (a SITL
measurement, not part of flying) is left out of it.

**Faults** (docs/RELIABILITY.md tables each with its test). No frame for ``frame_timeout_s``:
hold, log, and go on when frames return (give up and return home after
``LOST_CAMERA_GIVE_UP_S``). MAVLink lost (no telemetry for ``LINK_STALE_S`` wall seconds, or a
command unanswered): the policy pauses, the step under way is dropped and the log goes on (frames
and notes; no stale locations); the vehicle's own failsafe holds, then returns (PX4's
NAV_DLL_ACT). When the link is back and the vehicle is still holding, the mission resumes; if the
failsafe already returned or landed it, the daemon follows it down and the mission ends (it never
fights the failsafe); after ``LINK_GIVE_UP_S`` the daemon gives up and exits, the failsafe
flying. Started with the vehicle already armed or in the air (a daemon killed and restarted
mid-mission): no mission, it returns the vehicle home and lands, in a new log. A log that cannot
be written (disk full): said once, loudly (stderr, the status text on systemd and Zenoh), the
messages after it are counted as lost and the mission flies on. An operator reply that is
malformed, for an unknown or expired request, or outside the image is rejected by the link,
logged on ``/annotation/reply`` with its reason, and the mission goes on. Any other error returns
the vehicle home before it is raised.
"""
from __future__ import annotations

import asyncio
import concurrent.futures
import functools
import itertools
import logging
import time
from pathlib import Path

import cv2
import numpy as np
import zenoh

from flight.timing import PLATFORMS, TimingConfig
from flight.vehicle import TelemetryLost, VehicleError
from hil.link.frame import CameraFrame
from hil.link.keys import VehicleKeys
from hil.link.operator_link import Outcome, OperatorLink
from hil.mission.config import DaemonConfig
from hil.mission.feeds import ClockRate, FrameFeed, TruthFeed
from hil.mission.journal import Journal
from hil.mission.report import detections_px, link_lost, mission_status
from hil.mission.result import BackgroundLog, MissionResult
from hil.mission.step import MissionStepper, StepRecord, step_parts
from perception.frames import FrameGeometry

log = logging.getLogger("hil.mission")

LOST_CAMERA_GIVE_UP_S = 60.0
"""Wall seconds without frames after which the daemon stops waiting and returns home."""
LINK_STALE_S = 2.0
"""Wall seconds without any MAVLink telemetry that count as a lost link (MAVSDK heartbeats once a
wall second; the SITL streams telemetry at tens of hertz)."""
LINK_GIVE_UP_S = 120.0
"""Wall seconds the daemon waits for a lost MAVLink link before it gives up (the failsafe flies)."""


class Daemon:
    """One mission; :meth:`run` does it all. Construct inside a running loop."""

    def __init__(self, cfg: DaemonConfig, session, mission_log, scene_views, on_step=None, notifier=None):
        from perception.trainee import Trainee, TraineeConfig
        from policy.baselines import make_policy
        from policy.reward import RewardConfig

        self.cfg = cfg
        self.keys = VehicleKeys(cfg.vehicle)
        self.session = session
        self.result = MissionResult(Path(mission_log.path))
        self.mlog = BackgroundLog(mission_log, self.result, on_fail=self._log_failed_threadsafe)
        self.journal = Journal(self.mlog, self.result,
                               lambda: self.vehicle.vehicle_time_s if self.vehicle is not None else float("nan"))
        self._note = self.journal.note
        self.loop = asyncio.get_running_loop()
        self.views = scene_views
        self.profile = PLATFORMS[cfg.profile_name]
        self.timing = TimingConfig(self.profile, t_click_s=cfg.click_s)
        self.trainee = Trainee(TraineeConfig(seed=cfg.seed))
        self._trainee_exec = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="trainee")
        self._tracker_exec = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="tracker")
        self.policy = make_policy(cfg.policy, seed=cfg.seed, platform=cfg.profile_name)
        self.stepper = MissionStepper(self.views.disk, self.timing, RewardConfig(), self.trainee, self.policy)
        self.rate = ClockRate()
        self.frames = FrameFeed(session, self.keys.camera_frame, on_frame=self.journal.frame)
        self.truth = TruthFeed(session, self.keys.sim_truth)
        self.link = OperatorLink(session, cfg.vehicle, on_reject=self.journal.rejection,
                                 on_presence=self.journal.presence)
        self.geometry: FrameGeometry | None = None
        self.vehicle = None
        self._cache = None
        self._on_step = on_step
        self._decide_compute_s = 0.0
        self._arrival_seq: int | None = None
        from hil.mission.notify import Notifier
        self.notifier = notifier if notifier is not None else Notifier({})
        self._status_pub = session.declare_publisher(self.keys.status, encoding=zenoh.Encoding.APPLICATION_JSON,
                                                     congestion_control=zenoh.CongestionControl.DROP)
        self._phase, self._status_text, self._status_failed = "starting", "", False
        self._stop = asyncio.Event()
        self._stop_reason = ""

    # -- compute off the loop ------------------------------------------------------------------
    async def _trainee(self, fn, *args, **kw):
        return await self.loop.run_in_executor(self._trainee_exec, functools.partial(fn, *args, **kw))

    async def _tracker(self, fn, *args):
        return await self.loop.run_in_executor(self._tracker_exec, functools.partial(fn, *args))

    def _score(self) -> float:
        return self.trainee.average_precision_cached(self._cache, np.arange(self.views.n_views), self.views.boxes)

    def _view(self, frame: CameraFrame) -> np.ndarray:
        rgb = cv2.cvtColor(cv2.imdecode(np.frombuffer(frame.jpeg, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
        if self.geometry is None or (self.geometry.width_px, self.geometry.height_px) != (frame.width_px, frame.height_px):
            self.geometry = FrameGeometry(frame.width_px, frame.height_px, self.views.size)
        return self.geometry.view(rgb)

    # -- logging (loop thread; what is written: hil.mission.journal) -------------------------------
    def _log_failed_threadsafe(self, exc: BaseException) -> None:
        self.loop.call_soon_threadsafe(self._log_failed, exc)

    def _log_failed(self, exc: BaseException) -> None:
        """The log's file failed (on the loop): the status says so from now on (``_log_warning``)."""
        self._say(self._phase, f"{self._log_warning}{self._status_text}")

    @property
    def _log_warning(self) -> str:
        """The status text's prefix once the log has failed (first: texts are cut at 200 characters)."""
        return "" if self.result.log_failure is None else "MISSION LOG FAILED, not recording · "

    async def _log_vehicle(self) -> None:
        for tick in itertools.count():
            p = self.vehicle.position
            if p is not None and self.vehicle.telemetry_age_s < 1.0:     # no stale fixes while the link is lost
                self.journal.location(p)
                self.rate.sample(self.loop.time(), self.vehicle.vehicle_time_s)
            if tick % 2:
                self._publish_status()
            await asyncio.sleep(0.5)

    # -- status: systemd's STATUS= line and the Zenoh ``status`` the operators' pages show ----------
    def _say(self, phase: str, text: str, ready: bool = False) -> None:
        self._phase, self._status_text = phase, text
        if ready:
            self.notifier.ready(text)
        else:
            self.notifier.status(text)
        self._publish_status()

    def _publish_status(self) -> None:
        """Put the daemon's status on Zenoh; a failure is logged once and never stops the mission."""
        from hil.link.status import encode_status

        try:
            status = mission_status(
                vehicle_name=self.cfg.vehicle, phase=self._phase, text=self._status_text, stepper=self.stepper,
                vehicle=self.vehicle, disk=self.views.disk, last_step=self.result.steps[-1] if self.result.steps else None,
                mission_s=self.cfg.seconds, operators=self.link.operators_online())
            self._status_pub.put(encode_status(status))
        except Exception as exc:  # noqa: BLE001 - a status is for people; the mission flies on
            if not self._status_failed:
                self._status_failed = True
                self._note(f"could not publish the status ({type(exc).__name__}: {exc}); flying on", "warning")

    # -- the mission -------------------------------------------------------------------------------
    def request_stop(self, reason: str) -> None:
        """End the mission after the step under way (SIGTERM): then return or land as configured."""
        if not self._stop.is_set():
            self._stop_reason = reason
            self._stop.set()

    async def _beat(self) -> None:
        """WATCHDOG=1 at half systemd's interval, from the loop: a frozen loop stops the beats."""
        period_s = self.notifier.watchdog_s / 2.0
        while True:
            self.notifier.watchdog()
            await asyncio.sleep(period_s)

    async def run(self, vehicle) -> MissionResult:
        self.vehicle = vehicle
        cfg, res = self.cfg, self.result
        t_wall0, cpu0 = time.perf_counter(), time.process_time()
        beats = (asyncio.create_task(self._beat(), name="mission.watchdog")
                 if self.notifier.watchdog_s else None)
        self._say("starting", "scoring the base trainee on the scene's views")
        self._cache = await self._trainee(self.trainee.prepare_views, self.views.rgb)
        self.stepper.p0 = self.stepper.ap = res.p0 = res.ap = await self._trainee(self._score)
        self._note(f"scene {self.views.scene_seed}: P_0 = {res.p0:.3f} over {self.views.n_views} views "
                   f"(scoring the trainee's {self.trainee.scored_weights} weights)")
        self._say("connecting", "connecting to the autopilot")
        await vehicle.connect()
        await vehicle.wait_healthy()
        if cfg.origin is None:
            from hil.sim.placement import default_disk_origin
            vehicle.place_disk(*default_disk_origin(*vehicle.home, self.views.disk))
        else:
            vehicle.place_disk(*cfg.origin)
        airborne = vehicle.armed or vehicle.in_air
        if airborne:        # a daemon killed mid-mission and restarted: bring the vehicle home, fly nothing
            res.recovered = True
            self._note(f"the vehicle is already {'in the air' if vehicle.in_air else 'armed'} (mode "
                       f"{self._mode_name()}): a mission ended without landing; not flying one, returning it home",
                       "warning")
            self._say("returning", "found the vehicle in the air: returning it home, no mission", ready=True)
        else:
            self._say("waiting", f"ready: scene {self.views.scene_seed}, P_0 {res.p0:.3f}, waiting for an operator",
                      ready=True)
        logger = asyncio.create_task(self._log_vehicle(), name="mission.log.vehicle")
        try:
            if airborne:
                pass
            elif not await self.link.wait_for_operator(cfg.operator_wait_s):
                self._note(f"no operator online after {cfg.operator_wait_s:g} s: flying, asking nobody", "warning")
            if not self._stop.is_set() and not airborne:
                self._say("taking_off", "taking off")
                await vehicle.arm()
                await vehicle.takeoff(self.views.disk.h_m)
                k0, j0 = self.views.disk.n_orbits - 1, 0
                await vehicle.goto_grid(k0, j0)
                await vehicle.wait_mode_current()     # the status says the goto's mode, not take-off's
                self._note(f"on the disk at grid point ({k0}, {j0}); mission of {cfg.seconds:g} s, "
                           f"policy {cfg.policy}, platform {cfg.platform}")
                self._say("flying", f"on the disk at ({k0}, {j0}); policy {cfg.policy}, platform {cfg.platform}")
                decisions = asyncio.create_task(self._steps(), name="mission.decisions")
                await decisions
            if self._stop.is_set():
                self._note(f"mission ended early: {self._stop_reason}", "warning")
        finally:
            try:
                if vehicle.armed:
                    landing = "land" if self._stop.is_set() and cfg.on_stop == "land" else "return"
                    self._note("landing here" if landing == "land" else "returning home")
                    self._say(*(("landing", "landing") if landing == "land" else ("returning", "returning home")))
                    if landing == "land":
                        await vehicle.land(wait=True)
                    else:
                        await vehicle.return_to_launch(wait=True)
                    self._note("landed and disarmed")
            finally:
                self._phase, self._status_text = "landed", "landed; closing the log"
                self._publish_status()
                self.notifier.stopping(self._status_text)
                for task in (logger, beats):
                    if task is not None:
                        task.cancel()
                await asyncio.gather(*(t for t in (logger, beats) if t is not None), return_exceptions=True)
                res.wall_s = time.perf_counter() - t_wall0
                res.cpu_s = time.process_time() - cpu0
                res.frames_received, res.frames_dropped = self.frames.received, self.frames.dropped
                import resource
                res.peak_rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
        return res

    async def _steps(self) -> None:
        cfg, res, st = self.cfg, self.result, self.stepper
        after_seq = None
        freeze_after = _fault_freeze_after_steps()
        while st.t_elapsed_s < cfg.seconds and not self._stop.is_set():
            if freeze_after is not None and st.steps >= freeze_after:
                log.error("fault injection: the decision loop freezes the event loop now")
                time.sleep(3600.0)       # CURIOSITY_FAULT_FREEZE_AFTER_STEPS: tests of the watchdog
            ready_wall, ready_vehicle_s = self.loop.time(), self.vehicle.vehicle_time_s
            try:
                frame = await self._wait_frame(after_seq)
                if frame is None:
                    raise RuntimeError(f"the camera sent nothing for {LOST_CAMERA_GIVE_UP_S:g} s")
                rec = await self._step(frame, ready_wall, ready_vehicle_s)
            except VehicleError as exc:
                if not link_lost(exc, self.vehicle.telemetry_age_s, LINK_STALE_S):
                    raise
                if await self._ride_out_link_loss(exc):
                    after_seq = None
                    continue
                break
            res.steps.append(rec)
            self._say("flying", f"{self._log_warning}step {rec.index} {rec.kind} at ({rec.orbit}, {rec.angle}); "
                                 f"AP {rec.ap:.3f} (P_0 {rec.p0:.3f}); {rec.clicks} clicks; "
                                 f"{rec.t_elapsed_s:.0f} of {cfg.seconds:g} s")
            if self._on_step is not None:
                self._on_step(rec)
            res.ap, res.clicks = rec.ap, rec.clicks
            if cfg.end_on_win and rec.reward.get("win"):
                res.won = True
                self._note(f"won at step {rec.index}: AP {rec.ap:.3f} (P_0 {rec.p0:.3f}) after {rec.t_elapsed_s:.1f} s")
                break
            # After a move the next decision needs a frame taken at the new grid point: one newer than
            # any that had arrived by then. After a stay or a request the newest frame will do.
            after_seq = self._arrival_seq if rec.kind == "move" else None

    def _mode_name(self) -> str:
        mode = self.vehicle.flight_mode
        return "unknown" if mode is None else str(getattr(mode, "name", mode))

    async def _ride_out_link_loss(self, exc: VehicleError) -> bool:
        """The link is lost: pause the policy until it is back. True: resume the mission (the vehicle
        held); False: the failsafe returned or landed the vehicle, so the mission is over."""
        v = self.vehicle
        lost_wall = self.loop.time()
        self._note(f"MAVLink link lost ({exc}): policy paused; the vehicle's failsafe holds, then returns", "warning")
        self._say("holding", f"{self._log_warning}MAVLink link lost: policy paused, waiting for the link")
        if not await v.wait_link(LINK_GIVE_UP_S):
            self.result.link_losses.append((self.loop.time() - lost_wall, "gave up"))
            raise TelemetryLost(f"no MAVLink telemetry for {LINK_GIVE_UP_S:g} s: giving up, the vehicle's "
                                "failsafe flies it") from exc
        down_s, mode = self.loop.time() - lost_wall, self._mode_name()
        if v.armed and mode not in ("RETURN_TO_LAUNCH", "LAND"):
            self.result.link_losses.append((down_s, "resumed"))
            self._note(f"MAVLink link back after {down_s:.1f} s; the vehicle was holding ({mode}): resuming the mission")
            return True
        self.result.link_losses.append((down_s, "landed"))
        self._note(f"MAVLink link back after {down_s:.1f} s; the failsafe had the vehicle in {mode}"
                   f"{'' if v.armed else ', disarmed'}: following it down, the mission is over", "warning")
        return False

    async def _wait_frame(self, after_seq: int | None) -> CameraFrame | None:
        frame = await self.frames.next(after_seq, self.cfg.frame_timeout_s)
        if frame is not None:
            return frame
        self._note(f"no camera frame for {self.cfg.frame_timeout_s:g} s: holding", "warning")
        self._say("holding", f"holding: no camera frame for {self.cfg.frame_timeout_s:g} s")
        await self.vehicle.hold()
        frame = await self.frames.next(after_seq, LOST_CAMERA_GIVE_UP_S)
        if frame is not None:
            self._note("camera frames are back: going on")
        return frame

    def _timed_decide(self, view, k, j, online):
        t0 = time.perf_counter()
        try:
            return self.stepper.decide(view, k, j, operator_online=online)
        finally:
            self._decide_compute_s = time.perf_counter() - t0

    async def _round(self, view: np.ndarray, box) -> None:
        """One training round, padded on the vehicle clock to the profile's t_train."""
        t0 = self.vehicle.vehicle_time_s
        await self._trainee(self.stepper.train, view, box)
        if self.cfg.pad_rounds:
            remaining = self.profile.t_train_s - (self.vehicle.vehicle_time_s - t0)
            if remaining > 0:
                await self.vehicle.sleep_vehicle_s(remaining)

    async def _follow(self, after_seq: int) -> int:
        """Update the tracker on the newest frame newer than ``after_seq``; its seq."""
        frame = self.frames.newest
        if frame is None or frame.seq <= after_seq:
            return after_seq
        self.frames.take()
        await self._tracker(self.stepper.track, self._view(frame))
        return frame.seq

    async def _step(self, frame: CameraFrame, ready_wall: float, t0: float) -> StepRecord:
        """One action-step on ``frame``; ``t0`` is the vehicle time the daemon became free for it
        (so t_i holds any wait for a fresh frame after a move)."""
        v, st = self.vehicle, self.stepper
        t_frame = v.vehicle_time_s
        arrived_wall = self.frames.taken_arrival_wall_s
        self.result.frame_age_ms.append(max(0.0, ready_wall - arrived_wall) * 1e3)
        arrived_wall = max(arrived_wall, ready_wall)
        t_view = self.loop.time()
        view = self._view(frame)
        k, j = v.grid_position()
        t_decide = self.loop.time()
        cmd = await self._trainee(self._timed_decide, view, k, j, bool(self.link.operators_online()))
        done, t_decided = self.loop.time(), v.vehicle_time_s
        self.result.decision_ms.append((done - arrived_wall) * 1e3)
        self.result.decision_parts_ms.append(((t_view - arrived_wall) * 1e3, (t_decide - t_view) * 1e3,
                                              self._decide_compute_s * 1e3, (done - t_decide) * 1e3))
        self.journal.decision(frame, self.geometry, self.truth.get(frame.stamp_s), st.track_box, st.last_detections,
                              self.trainee.cfg.score_threshold)
        if cmd.note:
            self._note(f"step {st.steps}: {cmd.note}")
        trained = annotated = asked = False
        seq = frame.seq
        if cmd.kind == "train":
            await self._round(view, cmd.train_box)
            trained = True
            seq = await self._follow(seq)
        elif cmd.kind == "idle":
            await v.sleep_vehicle_s(self.timing.idle_s)
        elif cmd.kind == "ask":
            asked = True
            annotated = await self._ask(frame, view)
            trained = annotated
        else:  # move: fly while the round runs; the tracker follows the frames on the way
            goto = asyncio.create_task(v.goto_grid(*cmd.target), name="mission.goto")
            rnd = asyncio.create_task(self._round(view, cmd.train_box)) if cmd.train_box is not None else None
            try:
                while not goto.done():
                    seq = await self._follow(seq)
                    await asyncio.wait({goto}, timeout=0.05)
                await goto
            except BaseException:       # the link went (or a stop): no round left running unawaited
                if rnd is not None:
                    rnd.cancel()
                    await asyncio.gather(rnd, return_exceptions=True)
                raise
            self._arrival_seq = self.frames.newest.seq if self.frames.newest is not None else seq
            if rnd is not None:
                await rnd
                trained = True
            seq = await self._follow(seq)
        t_end = v.vehicle_time_s
        t_i = max(0.0, t_end - t0)
        parts = step_parts(t0, t_frame, t_decided, t_end)
        ap = await self._trainee(self._score) if trained else st.ap    # the weights changed only if a round ran
        rec = st.finish(cmd, t_i_s=t_i, ap=ap, trained=trained, annotated=annotated, asked=asked, t_parts_s=parts)
        self.journal.step(rec)
        return rec

    async def _ask(self, frame: CameraFrame, view: np.ndarray) -> bool:
        """A request on ``frame``; True when it came back with a box the trainee trained on."""
        cfg, st = self.cfg, self.stepper
        budget_wall_s = cfg.request_deadline_s / self.rate.rate
        self._say("flying", f"step {st.steps}: asking {', '.join(sorted(self.link.operators_online())) or 'nobody'} "
                            f"for a box ({cfg.request_deadline_s:g} s)")
        sent_ns = self.journal.now_ns()
        self.result.requests_sent += 1
        result = await self.link.request(
            frame.jpeg, frame.width_px, frame.height_px, budget_wall_s, frame_stamp_s=frame.stamp_s,
            deadline_vehicle_s=frame.stamp_s + cfg.request_deadline_s,
            detections=detections_px(self.geometry, *st.last_detections, self.trainee.cfg.score_threshold))
        rid = result.request_id or "none"
        if result.request_id is not None:
            self.journal.request(sent_ns, rid, cfg.request_deadline_s, frame, self.link.operators_online())
        if result.answered:
            self.result.annotation_round_trip_s.append(result.elapsed_s)
        if result.outcome is Outcome.BOX:
            self.journal.reply(rid, result.operator, box_px=list(result.box))
            box_view = self.geometry.box_to_view(result.box)
            if box_view is None:
                self._note(f"request {rid}: the box lies outside the trainee's view; not tracking")
                await self._tracker(st.answered, view, None)
                return False
            await self._tracker(st.answered, view, box_view)
            await self._round(view, box_view)
            return True
        if result.outcome is Outcome.NO_TARGET:
            self.journal.reply(rid, result.operator, no_target=True)
            await self._tracker(st.answered, view, None)
            return False
        self._note(f"request {rid}: {result.outcome.value}; the mission goes on", "warning")
        return False

    def save_detector(self) -> None:
        """Write the detector as it detects now (the scored weights: the average, by default)
        beside the log as ``<log>.detector.pt``, after any round in flight; a failure is logged
        and leaves the mission's result as it is."""
        path = self.result.log_path.with_suffix(".detector.pt")
        meta = {"scene_seed": int(self.views.scene_seed), "p0": float(self.result.p0), "ap": float(self.result.ap),
                "steps": len(self.result.steps), "log": self.result.log_path.name}
        try:
            self.result.detector_path = self._trainee_exec.submit(self.trainee.save, path, meta).result(timeout=30)
            self._note(f"detector written to {path.name} ({self.trainee.scored_weights} weights, "
                       f"{self.trainee.rounds} rounds, AP {self.result.ap:.3f})")
        except Exception as exc:            # a full disk must not turn a landed mission into a failure
            self._note(f"could not write the detector to {path}: {exc}", "warning")

    def close(self) -> None:
        for part in (self.link, self.frames, self.truth):
            part.close()
        self._status_pub.undeclare()
        self._trainee_exec.shutdown(wait=True)
        self._tracker_exec.shutdown(wait=True)
        self.mlog.drain()


def _fault_freeze_after_steps() -> int | None:
    """Fault injection for the watchdog's tests: ``CURIOSITY_FAULT_FREEZE_AFTER_STEPS=N`` makes the
    decision loop block the event loop after N steps (never set in service)."""
    import os

    value = os.environ.get("CURIOSITY_FAULT_FREEZE_AFTER_STEPS")
    return int(value) if value and value.isdigit() else None
