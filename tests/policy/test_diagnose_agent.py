"""scripts/diagnose_agent.py on a shipped agent: one short validation episode, its letters and shares."""
from pathlib import Path

from tests.scripts import load_script

ROOT = Path(__file__).resolve().parents[2]


def _script():
    return load_script("diagnose_agent")


def test_the_diagnosis_prints_every_step_and_shares_that_add_up(capsys):
    assert _script().main([str(ROOT / "policy" / "checkpoints" / "agent_A_wn0.pt"), "A", "0:1", "8"]) == 0
    out = capsys.readouterr().out.splitlines()
    steps = int(out[0].split(": ")[1].split(" steps")[0])
    actions, tracking = out[1].split()[1], out[2].split()[1]
    assert len(actions) == len(tracking) == steps > 0 and set(actions) <= set("SRlrfb") and set(tracking) <= {"0", "1"}
    shares = [float(line.rsplit(" ", 1)[1]) for line in out[3:-1]]
    assert abs(sum(shares) - 1.0) < 0.01 and out[-1].startswith("mean Q per action")


def test_the_diagnosis_explains_itself_without_arguments(capsys):
    assert _script().main([]) == 2
    assert "Usage:" in capsys.readouterr().out
