"""Paths the tests share. Every file here must exist: a missing one fails the tests, it never
skips them."""

from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent.parent
DATA = TESTS / "data"
#: The shipped Town07 Rel-0.5 policy the log fixtures were recorded with.
POLICY = ROOT / "fixtures" / "policies" / "town07-rel-0.5.rpol"
#: `reins run` of POLICY on Town07 route A, 2 episodes x 40 steps (see data/README.md).
LOG = DATA / "town07-A.mcap"
#: LOG with the action of decision TAMPERED_STEP changed.
TAMPERED = DATA / "town07-A-tampered.mcap"
TAMPERED_STEP = 45
LOG_EPISODES = 2
LOG_STEPS = 40


@pytest.fixture(scope="session")
def log():
    import reins

    return reins.read_log(LOG)
