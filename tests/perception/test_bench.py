"""``curiosity bench trainee`` end to end on one scene, and ``curiosity trainee`` argument errors."""
from __future__ import annotations

import json
import math

import pytest

from hil.cli import main

KEYS = ["p0_median", "rounds_to_085_median", "early_dip_median", "early_dip_max", "early_dip_share",
        "ap_after_1_median", "ap_after_3_median", "ap_after_10_median", "diversity_gain", "diversity_diff", "confusor_in_view",
        "t_train_ms", "eval30_ms", "eval180_ms", "eval180_full_ms", "eval180_loop_ms", "eval180_loop_ratio",
        "track_stay", "track_orbit", "track_radial"]


@pytest.mark.slow
def test_bench_trainee_prints_a_table_and_json_last(capsys):
    # no Random or heuristic episodes here (their round figures: tests/policy/test_bench_trainee.py)
    assert main(["bench", "trainee", "--scenes", "2", "--split", "val", "--max-rounds", "50",
                 "--repeats", "2", "--episode-seconds", "0", "--json"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    figures = json.loads(out[-1])
    for key in KEYS:
        assert key in figures, key
        assert any(line.startswith(key) for line in out[:-1]), key
    assert 0.0 <= figures["p0_median"] <= 1.0 and 0.0 < figures["confusor_in_view"] <= 1.0
    assert figures["rounds_to_085_median"] == math.inf or 0 <= figures["rounds_to_085_median"] <= 50
    assert figures["t_train_ms"] > 0 and figures["eval30_ms"] > 0
    assert figures["eval180_loop_ap_diff"] < 1e-9
    assert figures["track_stay"] > 0.95
    assert figures["scenes"] == 2 and 0.0 <= figures["early_dip_median"] <= figures["early_dip_max"]
    assert figures["warmup_rounds"] == 20 and figures["neg_weight"] == 0.03


def test_bad_arguments_exit_2_with_a_message(capsys):
    assert main(["trainee", "curve", "--rounds", "3"]) == 2
    assert "--rounds" in capsys.readouterr().err
    assert main(["trainee", "pretrain", "--steps", "0", "--work-dir", "/nonexistent/x"]) == 2
    assert "steps" in capsys.readouterr().err
