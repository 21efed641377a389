"""``curiosity world render``, ``curiosity bench world`` and the file round trip."""
import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from hil.cli import main
from perception.world import Scene, generate_scene
from perception.world.export import load_views, write_views


def test_world_render_writes_the_three_files(tmp_path, capsys):
    out = tmp_path / "scene7"
    assert main(["world", "render", "--seed", "7", "--out", str(out), "--size", "48"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["contact_sheet.png", "scene.json", "views.npz"]
    with np.load(out / "views.npz") as z:
        assert z["rgb"].shape == (6, 30, 48, 48, 3) and z["rgb"].dtype == np.uint8
        assert z["box"].shape == (6, 30, 4) and z["box"].dtype == np.float32
        assert z["visible"].dtype == bool and z["visible_frac"].shape == (6, 30)
        assert np.all(np.isnan(z["box"][~z["visible"]]))
    assert Scene.from_json(json.loads((out / "scene.json").read_text())) == generate_scene(7)
    sheet = cv2.imread(str(out / "contact_sheet.png"))
    assert sheet.shape[0] >= 6 * 48 and sheet.shape[1] >= 30 * 48
    assert str(out / "contact_sheet.png") in capsys.readouterr().out
    views = load_views(out)
    assert views.size == 48 and views.scene == generate_scene(7)


@pytest.mark.parametrize("argv, message", [
    (["--seed", "-3"], "--seed"),
    (["--seed", "1", "--size", "16"], "--size"),
    (["--seed", "1", "--n-obs", "-2"], "n_obs"),
])
def test_bad_arguments_exit_2_and_write_nothing(tmp_path, capsys, argv, message):
    out = tmp_path / "never"
    assert main(["world", "render", "--out", str(out), *argv]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_unwritable_output_exits_2_and_leaves_nothing(tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    assert main(["world", "render", "--seed", "1", "--out", str(blocker / "sub")]) == 2
    assert "not a folder" in capsys.readouterr().err
    assert main(["world", "render", "--seed", "1", "--out", str(blocker)]) == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]
    if os.geteuid() != 0:                               # root may write anywhere
        ro = tmp_path / "ro"
        ro.mkdir(mode=0o500)
        assert main(["world", "render", "--seed", "1", "--out", str(ro / "x")]) == 2
        assert list(ro.iterdir()) == []


def test_a_failed_write_leaves_the_old_output_untouched(tmp_path, monkeypatch):
    """A full disk cannot be arranged here, so the final rename is made to fail (fault injection)."""
    from perception.world import export
    out = tmp_path / "views"
    out.mkdir()
    (out / "scene.json").write_text("old")
    views = load_views_or_render(tmp_path)

    def boom(*_a, **_k):
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(export.os, "replace", boom)
    with pytest.raises(OSError):
        write_views(views, out)
    assert (out / "scene.json").read_text() == "old" and sorted(p.name for p in out.iterdir()) == ["scene.json"]
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []    # temp folder removed


def load_views_or_render(tmp_path: Path):
    src = tmp_path / "src"
    main(["world", "render", "--seed", "2", "--out", str(src), "--size", "32"])
    return load_views(src)


def test_load_views_refuses_damaged_files(tmp_path):
    views = load_views_or_render(tmp_path)
    out = tmp_path / "copy"
    write_views(views, out)
    (out / "views.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a readable rendered scene"):
        load_views(out)


def test_render_and_help_run_as_commands(tmp_path):
    env = {**os.environ, "MUJOCO_GL": "egl"}
    exe = [str(Path(sys.executable).parent / "curiosity")]
    r = subprocess.run(exe + ["world", "render", "--seed", "500000", "--out", str(tmp_path / "demo")],
                       capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "demo" / "contact_sheet.png").exists()
    r = subprocess.run(exe + ["world", "render", "--help"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "--seed" in r.stdout and "atomically" in r.stdout


def test_bench_world_reports_its_figures():
    import argparse

    from perception.world import bench
    figures = bench.run(argparse.Namespace(seeds=5))
    for key in ("scene_s_84", "scene_s_trainee", "peak_rss_mb", "n_seeds", "render_ms_per_view"):
        assert key in figures
    assert figures["n_seeds"] == 5 and 0 < figures["scene_s_84"] < 30 and figures["peak_rss_mb"] > 50
    json.dumps(figures)
    with pytest.raises(ValueError, match="at least 5"):
        bench.run(argparse.Namespace(seeds=2))
