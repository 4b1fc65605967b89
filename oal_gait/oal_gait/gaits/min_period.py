"""The measured period below which a gait's quasi-static prediction does not hold (issue 22).

A gait's ``validity.min_period_s`` (config/gaits/*.yaml, written by `oal validity --write` from
the side-by-side table of the quasi-static and MuJoCo engines) is the shortest period at which the
two agree. Running faster makes the robot's inertia matter (impacts on posts, saturated servos):
the gait generator warns and refuses such a period unless told to (``allow_below_min_period``);
the simulator, the study and `oal reproduce` default to a valid period (:func:`default_period`).
"""

from __future__ import annotations

from oal_gait.gaits.library import Gait

#: the period used where a gait has no measured minimum (the project's long-standing default)
FALLBACK_PERIOD_S = 4.0


class BelowMinPeriodError(ValueError):
    """A period shorter than the gait's measured minimum, without the override."""


def check_period(gait: Gait, period_s: float, allow_below: bool = False) -> str | None:
    """None when the period is valid for the gait (or nothing is measured); else a warning line.

    Raises BelowMinPeriodError for a period below the gait's ``min_period_s`` unless ``allow_below``;
    a gait whose table found no agreeing period is refused at every period unless ``allow_below``.
    """
    v = gait.validity
    if v is None:
        return None
    mp = v["min_period_s"]
    if mp is not None and period_s >= mp - 1e-9:
        return None
    where = f"{v['table']}, `{v['command']}`"
    if mp is None:
        msg = (
            f"gait {gait.name!r}: no tested period gives the quasi-static motion in dynamics ({where}); "
            f"period {period_s:g} s is not validated"
        )
    else:
        msg = (
            f"gait {gait.name!r}: period {period_s:g} s is below its min_period_s {mp:g} s, the shortest "
            f"at which the quasi-static prediction holds in dynamics ({where})"
        )
    if not allow_below:
        raise BelowMinPeriodError(
            f"{msg}; use a period >= {mp:g} s or allow_below_min_period"
            if mp is not None
            else f"{msg}; set allow_below_min_period to run it"
        )
    return msg + " (allowed: allow_below_min_period)"


def default_period(gait: Gait) -> tuple[float, str]:
    """A valid period for the gait and why: its min_period_s if longer than the fallback, else that."""
    mp = gait.min_period_s
    if mp is None or mp <= FALLBACK_PERIOD_S:
        why = (
            "not measured"
            if gait.validity is None
            else ("no tested period agrees" if mp is None else f"min_period_s {mp:g} s")
        )
        return FALLBACK_PERIOD_S, f"period {FALLBACK_PERIOD_S:g} s (default; gait {gait.name!r}: {why})"
    table = gait.validity["table"] if gait.validity else ""
    return mp, f"period {mp:g} s (gait {gait.name!r}'s min_period_s, {table})"
