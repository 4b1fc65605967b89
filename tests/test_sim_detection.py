"""The detection metrics of oal_sim.detection on hand-made events and percepts (what counts as what)."""

from __future__ import annotations

import numpy as np
import pytest

from oal_control.perception.types import Percept, SensedContact
from oal_sim.detection import Event, score


def percept(t: float, *keys: tuple[int, int]) -> Percept:
    contacts = tuple(SensedContact(link=k, side=s, post=None, t=t) for k, s in keys)
    return Percept(t=t, contacts=contacts, posts_ahead=np.zeros((0, 2)), clearance=None, valid=True,
                   source="proprioceptive")


def test_latency_is_the_first_matching_report_within_the_window() -> None:
    events = [Event(0, 1, 1.0, 1.5), Event(2, -1, 3.0, 3.1), Event(1, 1, 5.0, 6.0)]
    ps = [percept(0.96), percept(1.0), percept(1.04), percept(1.08, (0, 1)),  # 0.08 s late
          percept(3.0, (2, 1)),  # wrong side: not a detection of event 2, and a false alarm
          percept(5.3, (1, 1))]  # too late for event 3 (window 0.25 s), but not false (it is true now)
    lat, false = score(events, ps, window_s=0.25)
    assert lat[0] == pytest.approx(0.08) and lat[1] is None and lat[2] is None
    assert false == 1


def test_a_report_held_over_updates_is_one_alarm() -> None:
    ps = [percept(t, (4, -1)) for t in (1.0, 1.04, 1.08)] + [percept(1.12), percept(1.16, (4, -1))]
    lat, false = score([], ps)
    assert lat == [] and false == 2  # two onsets of a contact that never was


def test_oal_sim_detect_refuses_bad_arguments(capsys: pytest.CaptureFixture[str]) -> None:
    from oal_bringup.cli import main

    with pytest.raises(SystemExit, match=r"--seeds: 'x' is not N or N-M"):
        main(["sim-detect", "--seeds", "x", "--gaits", "travelling_wave", "--arenas", "free"])
    with pytest.raises(SystemExit, match="no arena 'nowhere'"):
        main(["sim-detect", "--arenas", "nowhere"])


def test_contact_categories_say_why_a_contact_is_hard_to_attribute() -> None:
    from oal_sim.detection import categories, clean

    side = Event(1, 1, 1.0, 1.5, 1.2, axial=0.1)
    ahead = Event(0, -1, 3.0, 3.02, 0.3, axial=0.97)  # a tap of a post ahead of the head tip
    tail = Event(6, 1, 1.1, 2.0, 2.0)  # starts within 0.25 s of the first
    assert clean(side, [side]) and categories(side, [side]) == []
    assert categories(side, [side, tail]) == ["overlap"]
    assert categories(ahead, [ahead]) == ["frontal", "short", "weak"] and not clean(ahead, [ahead])
