"""The `gait_state` codec: round trips, a message built by hand from the documented layout, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from oal_gait.gaits.library import find_gait
from oal_gait.gaits.schedule import GaitSchedule, Motion
from oal_gait.gaits.state_codec import (
    FIELDS,
    KEYS,
    STATES,
    STATUS_NAME,
    VERSION,
    GaitState,
    GaitStateError,
    decode_gait_state,
    encode_gait_state,
    parse_fields,
)


def random_states(n: int, seed: int = 3) -> list[GaitState]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        out.append(
            GaitState(
                state=str(rng.choice(STATES)),
                cycle=int(rng.integers(0, 1000)),
                phase=float(rng.uniform()),
                period_s=float(rng.uniform(0.1, 30.0)),
                gait=f"gait_{int(rng.integers(0, 9))}",
                cycles=int(rng.integers(0, 20)),
                envelope=float(rng.uniform()),
                blend=None if rng.uniform() < 0.5 else float(rng.uniform()),
                direction=int(rng.choice([1, -1])),
                gait_phase=float(rng.uniform()),
            )
        )
    return out


def test_round_trip_keeps_every_field() -> None:
    for s in random_states(200):
        kv = encode_gait_state(s)
        assert [k for k, _ in kv] == list(KEYS)  # every field, in the layout's order
        d = decode_gait_state(dict(kv))
        assert (d.state, d.cycle, d.gait, d.cycles, d.period_s) == (
            s.state,
            s.cycle,
            s.gait,
            s.cycles,
            s.period_s,
        )
        assert d.phase == pytest.approx(s.phase, abs=5e-10) and d.envelope == pytest.approx(
            s.envelope, abs=5e-10
        )
        assert (d.blend is None) == (s.blend is None)
        assert d.direction == s.direction and d.gait_phase == pytest.approx(s.gait_phase, abs=5e-10)
        if s.blend is not None:
            assert d.blend == pytest.approx(s.blend, abs=5e-10)
        assert d.running == (s.state != "idle")
        assert decode_gait_state(encode_gait_state(d)) == d  # the text form is a fixed point


def test_the_generator_samples_encode_and_decode() -> None:
    """Every state the real schedule goes through survives the codec (running true unless idle)."""
    sched = GaitSchedule(Motion.make(find_gait("sparse_ellipse"), 1.0), cycles=2, ramp_s=0.5)
    sched.start(0.0)
    seen = set()
    for t in np.arange(0.0, 4.0, 0.01):
        sample = sched.sample(float(t))
        d = decode_gait_state(encode_gait_state(sample.gait_state()))
        assert d.state == sample.state and d.cycle == sample.cycle and d.running == sample.running
        assert d.phase == pytest.approx(sample.phase, abs=5e-10) and d.gait == sample.gait == "sparse_ellipse"
        assert d.envelope == pytest.approx(sample.envelope, abs=5e-10) and d.cycles == 2
        seen.add(d.state)
    assert seen == set(STATES)


def test_a_message_built_by_hand_from_the_documented_layout() -> None:
    """A diagnostic_msgs/DiagnosticArray written from the module doc's table, not by the encoder."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    pairs = [
        ("gait", "sparse_ellipse"),
        ("cycle", "2"),
        ("phase", "0.250000000"),
        ("running", "true"),
        ("period_s", "4.0"),
        ("state", "running"),
        ("cycles", "3"),
        ("envelope", "1.000000000"),
        ("blend", ""),
        ("version", "2"),
        ("direction", "-1"),
        ("gait_phase", "0.750000000"),
    ]
    msg = DiagnosticArray(
        status=[
            DiagnosticStatus(name="other", values=[KeyValue(key="x", value="y")]),
            DiagnosticStatus(
                level=DiagnosticStatus.OK,
                name="gait_generator",
                message="running",
                hardware_id="sparse_ellipse",
                values=[KeyValue(key=k, value=v) for k, v in pairs],
            ),
        ]
    )
    st = next(s for s in msg.status if s.name == STATUS_NAME)
    d = decode_gait_state(st.values)  # KeyValue objects, not a mapping
    assert d == GaitState(
        state="running",
        cycle=2,
        phase=0.25,
        period_s=4.0,
        gait="sparse_ellipse",
        cycles=3,
        envelope=1.0,
        blend=None,
        direction=-1,
        gait_phase=0.75,
    )
    assert encode_gait_state(d) == pairs  # and the encoder writes exactly the documented strings
    assert VERSION == 2 and [f.key for f in FIELDS] == [k for k, _ in pairs]


def test_older_and_partial_messages() -> None:
    """Bags recorded before `version`, `cycles`, `envelope` existed decode; partial updates parse."""
    d = decode_gait_state(
        {"gait": "g", "cycle": "0", "phase": "0.5", "running": "true", "period_s": "2.0", "state": "ramp_in"}
    )
    assert d.cycles is None and d.envelope is None and d.blend is None and d.running
    v1 = decode_gait_state(
        {"cycle": "0", "phase": "0.5", "period_s": "2.0", "state": "running", "version": "1"}
    )
    assert v1.direction is None and v1.gait_phase is None  # layout 1: before run-time switches
    assert parse_fields({"state": "ramp_out", "cycle": "2"}) == {"state": "ramp_out", "cycle": 2}


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ({"state": "running", "cycle": "1", "phase": "0.1"}, r"missing key\(s\) period_s"),
        (
            {"state": "running", "cycle": "1", "phase": "0.1", "period_s": "1", "colour": "red"},
            r"unknown key\(s\) 'colour'",
        ),
        (
            {"state": "walking", "cycle": "1", "phase": "0.1", "period_s": "1"},
            "state 'walking' is not one of",
        ),
        (
            {"state": "running", "cycle": "one", "phase": "0.1", "period_s": "1"},
            "cycle 'one' is not a valid int",
        ),
        ({"state": "running", "cycle": "-1", "phase": "0.1", "period_s": "1"}, "cycle must be >= 0"),
        ({"state": "running", "cycle": "1", "phase": "1.5", "period_s": "1"}, r"phase must be in \[0, 1\]"),
        ({"state": "running", "cycle": "1", "phase": "nan", "period_s": "1"}, "phase must be finite"),
        (
            {"state": "running", "cycle": "1", "phase": "0.1", "period_s": "0"},
            "period_s must be a finite number > 0",
        ),
        (
            {"state": "running", "cycle": "1", "phase": "0.1", "period_s": "1", "running": "yes"},
            "running 'yes' is not a valid bool",
        ),
        (
            {"state": "ramp_in", "cycle": "1", "phase": "0.1", "period_s": "1", "running": "false"},
            "running 'false' contradicts state 'ramp_in'",
        ),
        (
            {"state": "running", "cycle": "1", "phase": "0.1", "period_s": "1", "version": "3"},
            "layout version 3 is not known",
        ),
        (
            {"state": "running", "cycle": "1", "phase": "0.1", "period_s": "1", "direction": "0"},
            "direction must be 1 or -1",
        ),
    ],
)
def test_bad_values_are_refused_with_the_key(values, message) -> None:
    with pytest.raises(GaitStateError, match=message):
        decode_gait_state(values)


def test_bad_containers_and_encoder_input() -> None:
    class KV:
        def __init__(self, key: str, value: str) -> None:
            self.key, self.value = key, value

    with pytest.raises(GaitStateError, match="key 'cycle' repeats"):
        decode_gait_state([KV("cycle", "1"), KV("cycle", "2")])
    with pytest.raises(GaitStateError, match="keys and values are strings"):
        decode_gait_state({"cycle": 1})  # type: ignore[dict-item]
    with pytest.raises(GaitStateError, match="mapping, KeyValue-like items or"):
        decode_gait_state(["cycle=1"])
    with pytest.raises(GaitStateError, match="period_s must be finite"):
        encode_gait_state(GaitState("running", 0, 0.5, math.inf))
    with pytest.raises(GaitStateError, match="state 'fast'"):
        encode_gait_state(GaitState("fast", 0, 0.5, 1.0))
