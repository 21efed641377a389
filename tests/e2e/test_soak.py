"""``curiosity bench soak`` end to end, cut to one short mission (the real processes, as the bench
runs them): its figures, and the JSON object on the last line."""
import json

import pytest

from hil.cli import main


@pytest.mark.slow
def test_a_short_soak_reports_its_figures(tmp_path, capsys):
    assert main(["bench", "soak", "--minutes", "0.2", "--speed", "10", "--mission-seconds", "10",
                 "--out", str(tmp_path), "--json"]) == 0
    figures = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for key in ("rss_growth_mb", "frames_dropped_share", "watchdog_missed", "log_mb_per_min", "missions"):
        assert key in figures
    assert figures["missions"] == 1 and figures["sim_minutes"] >= 0.2 and figures["log_errors"] == 0
    assert figures["watchdog_missed"] == 0 and 0 <= figures["frames_dropped_share"] < 1
    assert figures["log_mb_per_min"] > 0
    assert (tmp_path / "mission-0.mcap").exists()
