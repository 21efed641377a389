"""Soak: back-to-back SITL missions for a span of simulated time; memory, frames, watchdog, log rate.

One ``curiosity sitl`` (vehicle + camera) and one ``curiosity operator --auto`` run throughout, as
on a vehicle that flies all day; ``curiosity fly`` flies one mission per process, as systemd
starts it, each under a notify socket with a watchdog interval (``WATCHDOG_USEC``), until the
missions' logs span ``--minutes`` of vehicle time.

====================  ===========================================================================
figure                meaning
====================  ===========================================================================
missions              missions flown (each: take-off, ``--mission-seconds`` of steps, return, land)
sim_minutes           vehicle-clock minutes the missions' logs span (take-off to landing)
rss_growth_mb         the largest of: the SITL's and the operator's resident memory at the end less
                      after the first mission, and the last daemon's peak less the first's
sitl/operator_rss_growth_mb, daemon_peak_rss_first/last_mb: the parts of it
frames_dropped_share  frames the daemons replaced before any use / frames received, all missions
watchdog_missed       gaps between WATCHDOG=1 beats longer than the interval (``--watchdog-s``)
log_mb_per_min        MB of MCAP log per simulated minute
====================  ===========================================================================
"""
from __future__ import annotations

import argparse
import json
import os
import socket
import tempfile
import threading
import time
from pathlib import Path


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--minutes", type=float, default=30.0, help="simulated minutes to fly (default 30)")
    p.add_argument("--speed", type=float, default=10.0, help="SITL speed factor (default 10)")
    p.add_argument("--mission-seconds", type=float, default=300.0,
                   help="each mission's time, vehicle seconds (default 300, the paper's)")
    p.add_argument("--watchdog-s", type=float, default=4.0, help="the watchdog interval given to each daemon (default 4)")
    p.add_argument("--out", type=Path, default=None, help="keep the logs here (default: a temporary folder)")


def _rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


class _Beats:
    """A notify socket that keeps the wall time of every WATCHDOG=1 it receives."""

    def __init__(self, path: Path):
        self.path = path
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(str(path))
        self.sock.settimeout(0.2)
        self.beats: list[float] = []
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._listen, daemon=True)
        self._thread.start()

    def _listen(self) -> None:
        while not self._done.is_set():
            try:
                data = self.sock.recv(65536)
            except socket.timeout:
                continue
            if b"WATCHDOG=1" in data:
                self.beats.append(time.monotonic())

    def close(self) -> None:
        self._done.set()
        self._thread.join()
        self.sock.close()


def _span_s(log_path: Path) -> float:
    """Vehicle seconds from the log's first vehicle location to its last."""
    from logs.reader import read_log

    times = [t for t, _ in read_log(log_path, topics=("/vehicle/location",)).messages["/vehicle/location"]]
    return (times[-1] - times[0]) / 1e9 if len(times) > 1 else 0.0


def _mission(out: Path, n: int, fly_args: list[str], watchdog_s: float) -> tuple[dict, int]:
    """One ``curiosity fly`` under a notify socket: (its stats, the beats it missed)."""
    from hil.demo import ManagedProcess

    beats = _Beats(out / f"notify-{n}.sock")
    before = dict(os.environ)
    os.environ.update({"NOTIFY_SOCKET": str(beats.path), "WATCHDOG_USEC": str(int(watchdog_s * 1e6))})
    try:
        daemon = ManagedProcess(f"daemon-{n}", ["fly", *fly_args, "--stats", str(out / f"stats-{n}.json")], out)
    finally:
        os.environ.clear()
        os.environ.update(before)
    try:
        daemon.pump(False)
        code = daemon.proc.wait()
    finally:
        daemon.stop()
        beats.close()
    if code != 0:
        raise RuntimeError(f"mission {n} failed (daemon exit {code}); see {out}/daemon-{n}.log")
    missed = sum(1 for a, b in zip(beats.beats, beats.beats[1:]) if b - a > watchdog_s)
    return json.loads((out / f"stats-{n}.json").read_text()), missed


def run(args: argparse.Namespace) -> dict:
    from hil.demo import _free_udp_port, start_operator, start_sitl
    from hil.link.session import free_endpoint
    from perception.world.seeds import DEMO_SEED

    if not (args.minutes > 0 and 0.5 <= args.speed <= 20 and args.mission_seconds >= 10 and args.watchdog_s > 0):
        raise SystemExit("soak: --minutes > 0, --speed in [0.5, 20], --mission-seconds >= 10, --watchdog-s > 0")
    with tempfile.TemporaryDirectory(prefix="curiosity-bench-soak-") as tmp:
        out = Path(args.out) if args.out else Path(tmp)
        out.mkdir(parents=True, exist_ok=True)
        port, sitl_ep, daemon_ep = _free_udp_port(), free_endpoint(), free_endpoint()
        sitl = start_sitl(out, args.speed, DEMO_SEED, port, sitl_ep)
        operator = None
        stats, missed, spans, sizes, rss = [], 0, [], [], []
        t0 = time.monotonic()
        try:
            operator = start_operator(out, args.speed, 0.9, [daemon_ep, sitl_ep])
            config = out / "daemon.toml"
            config.write_text(f"[mission]\nseconds = {args.mission_seconds:g}\noperator_wait_s = 30\n"
                              "end_on_win = false\n")
            while sum(spans) < args.minutes * 60.0:
                n = len(stats)
                log_path = out / f"mission-{n}.mcap"
                fly_args = ["--config", str(config), "--url", f"udpin://0.0.0.0:{port}", "--listen", daemon_ep,
                            "--connect", sitl_ep, "--log", str(log_path)]
                s, m = _mission(out, n, fly_args, args.watchdog_s)
                stats.append(s)
                missed += m
                spans.append(_span_s(log_path))
                sizes.append(log_path.stat().st_size)
                rss.append((_rss_mb(sitl.proc.pid), _rss_mb(operator.proc.pid)))
                print(f"soak: mission {n + 1} done, {sum(spans) / 60:.1f} of {args.minutes:g} simulated minutes",
                      flush=True)
        finally:
            for p in (operator, sitl):
                if p is not None:
                    p.stop()
    received = sum(s["frames_received"] for s in stats)
    sitl_growth, op_growth = rss[-1][0] - rss[0][0], rss[-1][1] - rss[0][1]
    daemon_growth = stats[-1]["peak_rss_mb"] - stats[0]["peak_rss_mb"]
    minutes = sum(spans) / 60.0
    return {
        "missions": len(stats), "sim_minutes": minutes, "wall_minutes": (time.monotonic() - t0) / 60.0,
        "rss_growth_mb": max(sitl_growth, op_growth, daemon_growth),
        "sitl_rss_growth_mb": sitl_growth, "operator_rss_growth_mb": op_growth,
        "daemon_peak_rss_first_mb": stats[0]["peak_rss_mb"], "daemon_peak_rss_last_mb": stats[-1]["peak_rss_mb"],
        "frames_dropped_share": sum(s["frames_dropped"] for s in stats) / received if received else None,
        "watchdog_missed": missed,
        "log_mb_per_min": sum(sizes) / 1e6 / minutes if minutes > 0 else None,
        "steps": sum(s["steps"] for s in stats), "log_errors": sum(s["log_errors"] for s in stats),
        "speed": args.speed,
    }
