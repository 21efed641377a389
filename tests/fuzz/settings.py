"""How hard the fuzz tests push: a few hundred cases per target in ``make test``; set
``CURIOSITY_FUZZ_EXAMPLES=10000`` for the recorded run (docs/BENCHMARKS.md, "fuzz")."""
import os

from hypothesis import HealthCheck, settings

EXAMPLES = int(os.environ.get("CURIOSITY_FUZZ_EXAMPLES", "300"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])


class Count:
    """Outcomes of one fuzz target, checked at its end (so a strategy that never reaches the
    code under test is caught, not passed)."""

    def __init__(self) -> None:
        self.cases = self.accepted = self.refused = 0

    def summary(self) -> str:
        return f"{self.cases} cases: {self.accepted} accepted, {self.refused} refused"
