"""The companion's plain install (no sim extra) runs the companion's commands, and every command
that needs the sim extra says so in one line instead of an ImportError traceback.

The plain install is played here by ``tests/packaging/nosim`` on PYTHONPATH: its
``sitecustomize`` makes MuJoCo, JSBSim and pymavlink unimportable in the process and in every
process it starts. (``scripts/check-aarch64.sh`` does the same with a real install on aarch64.)
"""
from __future__ import annotations

import importlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from hil.cli.extras import MissingExtra, missing_extra, require
from tests.scripts import load_script

ROOT = Path(__file__).resolve().parents[2]
NOSIM = Path(__file__).resolve().parent / "nosim"
ENTRY = "import sys; from hil.cli import main; sys.exit(main(sys.argv[1:]))"
HINT = "pip install 'curiosity[sim]'"


def _nosim_env() -> dict:
    path = os.pathsep.join(p for p in (str(NOSIM), os.environ.get("PYTHONPATH", "")) if p)
    return dict(os.environ, PYTHONPATH=path)


def curiosity(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    """``curiosity ARGS`` as the companion's plain install runs it."""
    return subprocess.run([sys.executable, "-c", ENTRY, *args], cwd=ROOT, env=_nosim_env(), capture_output=True,
                          text=True, timeout=timeout)


def test_the_stand_in_hides_the_sim_extra():
    code = ("import importlib\nfor m in ('mujoco', 'jsbsim', 'pymavlink'):\n"
            "    try:\n        importlib.import_module(m); print('imported', m)\n"
            "    except ModuleNotFoundError as e:\n        print('absent', e.name)\n")
    out = subprocess.run([sys.executable, "-c", code], env=_nosim_env(), capture_output=True, text=True, timeout=60)
    assert out.stdout.split() == ["absent", "mujoco", "absent", "jsbsim", "absent", "pymavlink"], out


def test_companion_commands_work_without_the_sim_extra():
    code = (
        "import contextlib, io, json, sys\nfrom hil.cli import main\ncodes = {}\n"
        "for argv in ([], ['fly'], ['camera'], ['operator'], ['service', 'install'], ['keys', 'init'],"
        " ['log', 'summary'], ['trainee', 'pretrain'], ['sitl'], ['demo']):\n"
        "    with contextlib.redirect_stdout(io.StringIO()):\n"
        "        try:\n            main([*argv, '--help'])\n"
        "        except SystemExit as e:\n            codes[' '.join(argv)] = e.code\n"
        "print(json.dumps(codes))\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=_nosim_env(), capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    codes = json.loads(out.stdout.strip().splitlines()[-1])
    assert codes and set(codes.values()) == {0}, codes


@pytest.mark.parametrize("argv, needs", [
    (("sitl", "--duration", "1"), ("JSBSim", "pymavlink")),
    (("sitl", "--scene-seed", "3", "--duration", "1"), ("JSBSim", "pymavlink", "MuJoCo")),
    (("demo", "--seconds", "5", "--out", "{tmp}"), ("JSBSim", "pymavlink", "MuJoCo")),
    (("world", "render", "--seed", "1", "--out", "{tmp}"), ("MuJoCo",)),
    (("train", "--platform", "A", "--steps", "10", "--out", "{tmp}/run"), ("MuJoCo",)),
])
def test_sim_commands_name_the_extra(tmp_path, argv, needs):
    out = curiosity(*(a.format(tmp=tmp_path) for a in argv))
    assert out.returncode == 2, out
    assert "Traceback" not in out.stderr, out.stderr
    line = out.stderr.strip().splitlines()[-1]
    assert line.startswith(f"curiosity {argv[0]}: error: this needs ") and HINT in line, line
    assert all(name in line for name in needs), line


def test_service_install_without_the_sim_extra(tmp_path):
    prefix = tmp_path / "opt" / "curiosity"
    (prefix / ".venv" / "bin").mkdir(parents=True)
    (prefix / ".venv" / "bin" / "curiosity").touch()
    out = curiosity("service", "install", "--prefix", str(prefix), "--root", str(tmp_path / "root"))
    assert out.returncode == 0, out
    unit = (tmp_path / "root" / "etc" / "systemd" / "system" / "curiosity-companion.service").read_text()
    assert f"ExecStart={prefix}/.venv/bin/curiosity fly" in unit
    assert (tmp_path / "root" / "etc" / "curiosity" / "daemon.toml").exists()


@pytest.mark.slow
def test_companion_job_without_the_sim_extra(tmp_path):
    """The daemon's step on a SITL camera frame: base trainee, shipped agent, detect, one decision."""
    job = load_script("companion_job")
    frame = tmp_path / "frame.jpg"
    made = job.make_frame(frame)               # the SITL host's part: this process has the sim extra
    assert made["size"] == [748, 420] and frame.stat().st_size > 10_000
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "companion_job.py"), "run", str(frame), "--json"],
                         cwd=tmp_path, env=_nosim_env(), capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["agent"] == "agent_A_wn0.pt" and result["trainee"] == "base.pt"
    assert result["action"] in ("stay", "request", "left", "right", "forward", "backward")
    assert len(result["q_values"]) == 6 and result["detections"] >= 0


def test_missing_extra_reads_the_cause_chain():
    try:
        try:
            raise ModuleNotFoundError("No module named 'mujoco.egl'", name="mujoco.egl")
        except ModuleNotFoundError as exc:
            raise RuntimeError("renderer failed") from exc
    except RuntimeError as exc:
        found = missing_extra(exc)
    assert isinstance(found, MissingExtra) and found.extra == "sim" and found.modules == ("mujoco",)
    assert missing_extra(ModuleNotFoundError("No module named 'numpy'", name="numpy")) is None
    assert missing_extra(ValueError("x")) is None
    assert "pip install 'curiosity[ray]'" in str(MissingExtra("ray"))


def test_require_names_every_absent_module(monkeypatch):
    real = importlib.import_module

    def fake(name, *a):
        if name in ("jsbsim", "mujoco"):
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return real(name, *a)

    monkeypatch.setattr(importlib, "import_module", fake)
    with pytest.raises(MissingExtra) as info:
        require("jsbsim", "pymavlink", "mujoco")
    assert info.value.modules == ("jsbsim", "mujoco")
    assert "JSBSim" in str(info.value) and "MuJoCo" in str(info.value) and HINT in str(info.value)
