"""The closed-loop benchmark's start rule: where the controllers begin (issue 20)."""

from __future__ import annotations

import pytest

from oal_sim.closed_loop_bench import CONTROLLER_START_GAIT, BenchError, BenchSettings, controller_start

TABLE = {
    "head_contact_left_ellipse": {"best_phase": 0.5, "mean_by_phase_bl": {"0.0": 0.2, "0.5": 0.36}},
    "arena_sparse": {"best_phase": 0.25, "mean_by_phase_bl": {"0.0": 0.1, "0.25": 0.44}},
    "travelling_wave": {"best_phase": 0.0, "mean_by_phase_bl": {"0.0": 0.05}},
}


def test_the_best_rule_starts_on_the_furthest_open_loop_gait_at_its_best_phase():
    assert controller_start(TABLE, "best") == ("arena_sparse", 0.25)
    assert controller_start(TABLE, "fixed") == (CONTROLLER_START_GAIT, 0.5)
    with pytest.raises(BenchError, match="start must be one of best, fixed"):
        BenchSettings(start="random")
