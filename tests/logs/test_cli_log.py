"""``curiosity log summary`` end to end through hil.cli.main."""
import json

import pytest

from hil.cli import main
from logs.summary import JSON_KEYS
from tests.logs.synthetic import write_mission
from tests.logs.test_summary import BY_HAND


def run(argv) -> int:
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


@pytest.fixture(scope="module")
def log_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("cli") / "mission.mcap"
    write_mission(path, fsync=False)
    return path


def test_text_summary(log_path, capsys):
    assert run(["log", "summary", str(log_path)]) == 0
    out = capsys.readouterr().out
    assert "[complete]" in out and "duration      11.6 s    steps 5    clicks 2" in out
    assert "0.100 at start -> 0.500 at end" in out
    assert f"{0.4 / 11.6:.3e}" in out and f"{0.2:.3e}" in out
    assert any(line.split()[:2] == ["left", "2"] and line.split()[4:] == [f"{(4.0 + 4.4) / 2 / 3.6:.2f}", "-", "-", "-"]
               for line in out.splitlines())                  # no parts in these steps: said as "-"


def test_json_summary_and_plot(log_path, tmp_path, capsys):
    png = tmp_path / "ap.png"
    assert run(["log", "summary", str(log_path), "--json", "--plot", str(png)]) == 0
    got = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert list(got) == list(JSON_KEYS)
    assert got["steps"] == BY_HAND["steps"] and got["itb_u"] == pytest.approx(BY_HAND["itb_u"])
    assert got["time_ratio"] == pytest.approx(BY_HAND["time_ratio"])
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_missing_file_exits_2(tmp_path, capsys):
    assert run(["log", "summary", str(tmp_path / "none.mcap")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_corrupt_file_exits_1_without_traceback(tmp_path, capsys):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"\x00" * 100)
    assert run(["log", "summary", str(bad), "--json"]) == 1
    err = capsys.readouterr().err
    assert "not a readable MCAP file" in err and "Traceback" not in err


def test_truncated_file_is_summarised_with_a_warning(log_path, tmp_path, capsys):
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(log_path.read_bytes()[:-200])           # summary section and footer gone
    assert run(["log", "summary", str(cut), "--json"]) == 0
    captured = capsys.readouterr()
    assert "truncated" in captured.err
    assert json.loads(captured.out)["steps"] == 5


def test_log_needs_an_action(capsys):
    assert run(["log"]) == 2
