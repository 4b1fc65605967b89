"""Contact detection measured against the simulator's true contacts (oal_sim.world), not perception's model.

A trial of an open-loop gait runs on the World; the servos' present load is read through the AX-12A
register model (oal_driver.mock.load_register, config/servo_load.yaml) and their positions are quantised
to ticks, as the driver's joint_states carry them; ProprioPerception (and, for comparison, LabPerception on
the World's markers) is fed every step. Truth: the World's post contacts that carry force, per link and
side. Metrics (docs/perception.md):

- an event is a maximal run of steps in which a link touches a post on one side (gaps up to
  ``merge_gap_s`` merged); it is detected when a percept within ``window_s`` of its start reports that
  link and side; latency = the first such percept's time minus the event's start;
- a false alarm is a reported (link, side) that appears in a percept while no true contact of that link
  and side was present in the last ``window_s``; counted per gait cycle and per perception update.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from functools import partial
from typing import Any

import numpy as np

from oal_control.perception.lab import LabPerception
from oal_control.perception.proprio import (
    ContactTracker,
    Evidence,
    ProprioPerception,
    ProprioSettings,
    decide,
)
from oal_control.perception.statics import GroundStatics
from oal_control.perception.types import Percept
from oal_description.arena import load_arena
from oal_description.robot import load_robot
from oal_driver.mock.load_register import LoadNoise, LoadRegisterModel, load_noise
from oal_driver.protocol.units import RAD_PER_TICK
from oal_gait.gaits.library import find_gait
from oal_sim.cluster import map_ordered
from oal_sim.contacts import POST
from oal_sim.lcp import ContactSolveError
from oal_sim.study import PhaseShifted
from oal_sim.world import ShapeDrive, TrialRecord, World, WorldError, simulate_gait

#: "links 1 to 3" of the issue in the paper's numbering (i0 = 1 is the head): 0-based indices 0, 1, 2.
LINKS_OF_INTEREST = (0, 1, 2)
WINDOW_S = 0.25
MERGE_GAP_S = 0.1
GAITS = ("head_contact_left_ellipse", "refined_link1_left", "refined_link2_left", "travelling_wave",
         "sparse_ellipse")
ARENAS = ("sparse_posts", "dense_posts")


@dataclass(frozen=True)
class Event:
    """One true contact: link (0-based), side (+1 post on the link's left), start and end times (s)."""

    link: int
    side: int
    t0: float
    t1: float
    peak_n: float = 0.0  # the largest force of the contact (N)
    axial: float = 0.0  # largest |cos| of the post normal to the link axis in the first 0.1 s (1: ahead)


@dataclass(frozen=True)
class Case:
    """One trial: a gait started at a phase in a seeded arena."""

    gait: str
    arena: str
    seed: int
    start_phase: float
    cycles: int = 3
    period_s: float = 4.0
    steps_per_cycle: int = 100


@dataclass
class CaseResult:
    case: Case
    updates: int
    sim_cycles: float  # gait cycles simulated (ramp included)
    events: list[Event]
    latency: dict[str, list[float | None]]  # per source: each event's latency (None = missed)
    false_alarms: dict[str, int]
    error: str | None = None
    proprio_s: float = 0.0  # wall time of proprioceptive perception (s)
    trace: list[tuple[float, str, Evidence | None]] = field(default_factory=list)  # per update, for replays
    contacts: list[ContactRow] = field(default_factory=list)  # per event, with run_case(..., contacts=True)


@dataclass(frozen=True)
class ContactRow:
    """What one true contact does to the joints in its first ``window_s``, at the step it moves them most:
    the post's force, the World's servo torques minus the free-ground torques of the same shape and rate
    (the change the post causes, N m, joints head to tail), and the present load read through the register
    minus the same free-ground torques (what the register reports of that change)."""

    event: Event
    t: float  # s, the step
    force_n: float  # the post's force on the link at that step
    dtau_nm: tuple[float, ...]
    register_nm: tuple[float, ...]


def _side(u: np.ndarray, point: np.ndarray, centre: np.ndarray) -> int:
    rel = centre - point
    return 1 if u[0] * rel[1] - u[1] * rel[0] >= 0.0 else -1


def true_events(rec: TrialRecord, posts: np.ndarray, merge_gap_s: float = MERGE_GAP_S) -> list[Event]:
    """The World's post contacts carrying force, as events per (link, side); step k is dated rec.t[k + 1]."""
    runs: dict[tuple[int, int], list[tuple[float, float, float]]] = {}
    for k, c in enumerate(rec.contacts):
        t = float(rec.t[k + 1])
        keys: dict[tuple[int, int], tuple[float, float]] = {}
        for link1, kind, ob, pt, f in zip(c["link"], c["kind"], c["obstacle"], c["point"], c["force"],
                                          strict=True):
            if int(kind) != POST:
                continue
            li = int(link1) - 1
            h = rec.links[k, li, 2]
            u = np.array([math.cos(h), math.sin(h)])
            normal = np.asarray(pt) - posts[int(ob)]
            axial = abs(float(normal @ u)) / max(float(np.linalg.norm(normal)), 1e-12)
            key = (li, _side(u, np.asarray(pt), posts[int(ob)]))
            f0, a0 = keys.get(key, (0.0, 0.0))
            keys[key] = (f0 + float(f), max(a0, axial))
        for key, (f, a) in keys.items():
            runs.setdefault(key, []).append((t, f, a))
    events = []
    for (li, side), samples in runs.items():
        start = prev = samples[0][0]
        peak, axial = 0.0, samples[0][2]
        for t, f, a in samples:
            if t - prev > merge_gap_s + 1e-9:
                events.append(Event(li, side, start, prev, peak, axial))
                start, peak, axial = t, 0.0, a
            prev, peak = t, max(peak, f)
            if t <= start + merge_gap_s + 1e-9:  # the normal over the contact's first merge_gap_s
                axial = max(axial, a)
        events.append(Event(li, side, start, prev, peak, axial))
    return sorted(events, key=lambda e: (e.t0, e.link))


def score(events: Sequence[Event], percepts: Sequence[Percept], window_s: float = WINDOW_S,
          link_tolerance: int = 0) -> tuple[list[float | None], int]:
    """Each event's latency (None: not detected within window_s) and the false alarms of the percepts;
    ``link_tolerance`` 1 lets a report on a neighbouring link (same side) count as that link's."""
    lat: list[float | None] = []
    tol = link_tolerance
    for e in events:
        hit = None
        for p in percepts:
            if e.t0 - 1e-9 <= p.t <= e.t0 + window_s + 1e-9 and any(
                    abs(c.link - e.link) <= tol and c.side == e.side for c in p.contacts):
                hit = p.t - e.t0
                break
        lat.append(hit)
    false = 0
    before: set[tuple[int, int]] = set()
    for p in percepts:
        now = {(c.link, c.side) for c in p.contacts}
        for key in now - before:
            if not any(abs(e.link - key[0]) <= tol and e.side == key[1] and e.t0 - window_s - 1e-9 <= p.t
                       <= e.t1 + window_s + 1e-9 for e in events):
                false += 1
        before = now
    return lat, false


def contact_rows(rec: TrialRecord, events: Sequence[Event], effort: np.ndarray, statics: GroundStatics,
                 window_s: float = WINDOW_S) -> list[ContactRow]:
    """Per event: the torque change its post causes (World torques minus free ground at the true shape and
    rate) and the register's view of it, at the step within ``window_s`` of its start where it is largest."""
    assert rec.joint_torque is not None
    tau, t = rec.joint_torque, rec.t[1:]
    cache: dict[int, np.ndarray] = {}

    def free(k: int) -> np.ndarray:
        if k not in cache:
            dt = float(rec.t[k + 1] - rec.t[k])
            cache[k] = statics.free(0.5 * (rec.r[k] + rec.r[k + 1]), (rec.r[k + 1] - rec.r[k]) / dt)
        return cache[k]

    rows = []
    for e in events:
        steps = np.flatnonzero((t >= e.t0 - 1e-9) & (t <= e.t0 + window_s + 1e-9)).tolist()
        best = max(steps, key=lambda k: float(np.max(np.abs(tau[k] - free(k)))))
        dtau = tau[best] - free(best)
        c = rec.contacts[best]
        force = sum(float(f) for link1, kind, f in zip(c["link"], c["kind"], c["force"], strict=True)
                    if int(kind) == POST and int(link1) - 1 == e.link)
        rows.append(ContactRow(e, float(t[best]), force, tuple(float(x) for x in dtau),
                               tuple(float(x) for x in effort[best] - free(best))))
    return rows


def run_case(case: Case, noise: LoadNoise | None = None, settings: ProprioSettings | None = None,
             lab: bool = True, contacts: bool = False) -> CaseResult:
    """Simulate one case and measure proprioceptive (and lab) detection against the World's contacts
    (``contacts``: also each contact's torque change and the register's view of it, contact_rows)."""
    import time

    robot = load_robot()
    arena = load_arena(case.arena, robot, seed=case.seed)
    gait = PhaseShifted(find_gait(case.gait).evaluator(), case.start_phase)
    ramp = 0.5 * case.period_s
    drive = ShapeDrive(gait, case.period_s, 1.0, ramp)
    try:
        world = World(robot, arena, start_pose=arena.start_pose)
        rec = simulate_gait(world, drive, case.cycles, case.steps_per_cycle, exact_clearance=False)
    except (WorldError, ContactSolveError) as exc:
        return CaseResult(case, 0, 0.0, [], {}, {}, error=str(exc))
    assert rec.joint_torque is not None
    events = true_events(rec, arena.posts)
    loads = LoadRegisterModel.for_robot(robot, noise, seed=case.seed * 7919 + len(case.gait))
    proprio = ProprioPerception(robot, settings)
    effort = np.array([loads.effort_nm(rec.joint_torque[k], robot.actuator.torque_limit)
                       for k in range(len(rec.contacts))])
    t0 = time.perf_counter()
    pp, trace = feed_proprio(proprio, effort, rec, drive)
    wall = time.perf_counter() - t0
    latency: dict[str, list[float | None]] = {}
    false: dict[str, int] = {}
    latency["proprioceptive"], false["proprioceptive"] = score(events, pp)
    latency["proprioceptive_pm1"], false["proprioceptive_pm1"] = score(events, pp, link_tolerance=1)
    if lab:
        lp = LabPerception(robot, arena)
        markers = world.markers_at(rec.r, rec.pose)
        lab_percepts = [lp.update(float(rec.t[k + 1]), markers[k + 1], True)
                        for k in range(len(rec.contacts))]
        latency["lab"], false["lab"] = score(events, lab_percepts)
    n = len(rec.contacts)
    rows = contact_rows(rec, events, effort, proprio.statics) if contacts else []
    return CaseResult(case, n, float(rec.t[-1] - rec.t[0]) / case.period_s, events, latency, false,
                      proprio_s=wall, trace=trace, contacts=rows)


def feed_proprio(proprio: ProprioPerception, effort: np.ndarray, rec: TrialRecord, drive: ShapeDrive
                 ) -> tuple[list[Percept], list[tuple[float, str, Evidence | None]]]:
    """Percepts of every step (goal = the gait's angles, position in ticks, ``effort`` (steps, J) the
    present load read through the register, N m) and each update's evidence (for :func:`replay`)."""
    out, trace = [], []
    for k in range(len(rec.contacts)):
        t = float(rec.t[k + 1])
        goal = drive.angles(np.array(t))
        position = np.rint(rec.r[k + 1] / RAD_PER_TICK) * RAD_PER_TICK
        out.append(proprio.update(t, goal, position, effort[k]))
        trace.append((t, proprio.last_kind, proprio.last_evidence))
    return out, trace


def replay(trace: Sequence[tuple[float, str, Evidence | None]], settings: ProprioSettings) -> list[Percept]:
    """The percepts ProprioPerception would give with other decision settings, from recorded evidence
    (the evidence's own figures -- noise, floor, points -- stay those of the run)."""
    tracker = ContactTracker(settings.confirm, settings.window, settings.gain)
    out = []
    for t, kind, ev in trace:
        if kind == "reset":
            tracker.reset()
        elif kind == "evidence" and ev is not None:
            tracker.update(t, decide(ev, settings))
        contacts = tracker.contacts if kind != "reset" else ()
        out.append(Percept(t=t, contacts=contacts, posts_ahead=np.zeros((0, 2)), clearance=None,
                           valid=kind != "reset", source="proprioceptive"))
    return out


def rescore(results: Sequence[CaseResult], settings: ProprioSettings) -> list[CaseResult]:
    """The results with proprioception's latencies and false alarms replayed under ``settings``."""
    out = []
    for r in results:
        if r.error is not None:
            out.append(r)
            continue
        pp = replay(r.trace, settings)
        lat, fa = score(r.events, pp)
        lat1, fa1 = score(r.events, pp, link_tolerance=1)
        out.append(replace(r, latency={**r.latency, "proprioceptive": lat, "proprioceptive_pm1": lat1},
                           false_alarms={**r.false_alarms, "proprioceptive": fa, "proprioceptive_pm1": fa1}))
    return out


def cases(arenas: Sequence[str], seeds: Sequence[int], gaits: Sequence[str], cycles: int, period_s: float,
          steps_per_cycle: int) -> list[Case]:
    """Every gait in every seeded arena; the start phase drawn from the seed (the same for every gait)."""
    out: list[Case] = []
    for a in arenas:
        for s in seeds:
            phase = float(np.random.default_rng([20, s]).uniform(0.0, 1.0))
            out.extend(Case(g, a, s, phase, cycles, period_s, steps_per_cycle) for g in gaits)
    return out


def _run(case: Case, noise: LoadNoise | None, lab: bool, settings: ProprioSettings | None,
         contacts: bool) -> CaseResult:
    return run_case(case, noise, settings, lab=lab, contacts=contacts)


def run_cases(items: Sequence[Case], noise: LoadNoise | None = None, jobs: int = 1, lab: bool = True,
              settings: ProprioSettings | None = None, contacts: bool = False) -> list[CaseResult]:
    return map_ordered(partial(_run, noise=noise, lab=lab, settings=settings, contacts=contacts), items,
                       workers=jobs, label="sim-detect")


def isolated(e: Event, events: Sequence[Event], window_s: float = WINDOW_S) -> bool:
    """No other contact of the body while this one starts (within window_s after its start)."""
    return not any(o is not e and o.t0 <= e.t0 + window_s and o.t1 >= e.t0 for o in events)


#: A contact whose post normal is within 25 degrees of the link axis is frontal (a post ahead of the head
#: tip): its side is the sign of a lateral force under a tenth of the whole, which the torques hardly carry.
FRONTAL_AXIAL = 0.9
#: The weakest and the shortest contact counted as clean (N, s): below them a contact is a tap.
CLEAN_PEAK_N = 0.5
CLEAN_DURATION_S = 0.05


def clean(e: Event, events: Sequence[Event], window_s: float = WINDOW_S) -> bool:
    """A contact the torques can attribute: isolated, not frontal, CLEAN_PEAK_N for CLEAN_DURATION_S."""
    return not categories(e, events, window_s)


def _rate(lat: Sequence[float | None]) -> float | None:
    return sum(x is not None for x in lat) / len(lat) if lat else None


def summarize(results: Sequence[CaseResult], links: Sequence[int] = LINKS_OF_INTEREST,
              window_s: float = WINDOW_S) -> dict[str, Any]:
    """Per source and arena: detection rate within window_s on ``links``, latency, false alarms per cycle."""
    out: dict[str, Any] = {"window_s": window_s, "links_0_based": list(links),
                           "links_paper_i0": [k + 1 for k in links], "per_arena": {}}
    arenas = sorted({r.case.arena for r in results})
    sources = sorted({s for r in results for s in r.latency})
    for a in [*arenas, "all"]:
        rows = [r for r in results if (a == "all" or r.case.arena == a) and r.error is None]
        entry: dict[str, Any] = {"trials": len(rows), "failed": sum(r.error is not None for r in results
                                                                  if a in ("all", r.case.arena))}
        cycles = sum(r.sim_cycles for r in rows)
        updates = sum(r.updates for r in rows)
        for src in sources:
            lat = [x for r in rows for e, x in zip(r.events, r.latency.get(src, []), strict=True)
                   if e.link in links]
            alone = [x for r in rows for e, x in zip(r.events, r.latency.get(src, []), strict=True)
                     if e.link in links and isolated(e, r.events)]
            tidy = [x for r in rows for e, x in zip(r.events, r.latency.get(src, []), strict=True)
                    if e.link in links and clean(e, r.events)]
            lat_all = [x for r in rows for x in r.latency.get(src, [])]
            hits = sorted(x for x in lat if x is not None)
            fa = sum(r.false_alarms.get(src, 0) for r in rows)
            entry[src] = {
                "events": len(lat),
                "detected": len(hits),
                "detection_rate": _rate(lat),
                "detection_rate_all_links": _rate(lat_all),
                "events_isolated": len(alone),
                "detection_rate_isolated": _rate(alone),
                "events_clean": len(tidy),
                "detection_rate_clean": _rate(tidy),
                "events_frontal": sum(e.link in links and e.axial > FRONTAL_AXIAL
                                      for r in rows for e in r.events),
                "events_all_links": len(lat_all),
                "latency_median_s": float(np.median(hits)) if hits else None,
                "latency_p90_s": float(np.percentile(hits, 90)) if hits else None,
                "false_alarms": fa,
                "false_alarms_per_gait_cycle": fa / cycles if cycles else None,
                "false_alarms_per_update": fa / updates if updates else None,
            }
        entry["gait_cycles"] = cycles
        entry["updates"] = updates
        wall = sum(r.proprio_s for r in rows)
        entry["proprio_ms_per_update"] = 1000.0 * wall / updates if updates else None
        out["per_arena"][a] = entry
    out["cases"] = [{**asdict(r.case), "error": r.error, "events": len(r.events),
                     "false_alarms": r.false_alarms,
                     "detected": {s: sum(x is not None for x in v) for s, v in r.latency.items()}}
                    for r in results]
    return out


def categories(e: Event, events: Sequence[Event], window_s: float = WINDOW_S) -> list[str]:
    """Why a contact may be hard to attribute: overlap (another contact on as it starts), frontal (a post
    ahead of the head tip), short (under CLEAN_DURATION_S), weak (under CLEAN_PEAK_N); none = clean."""
    out = []
    if not isolated(e, events, window_s):
        out.append("overlap")
    if e.axial > FRONTAL_AXIAL:
        out.append("frontal")
    if e.t1 - e.t0 < CLEAN_DURATION_S:
        out.append("short")
    if e.peak_n < CLEAN_PEAK_N:
        out.append("weak")
    return out


def contact_table(results: Sequence[CaseResult], links: Sequence[int] = LINKS_OF_INTEREST
                  ) -> list[dict[str, Any]]:
    """The per-contact rows of the results (run_case with contacts=True) on ``links``, for --contacts."""
    out = []
    for r in results:
        lat = r.latency.get("proprioceptive", [None] * len(r.contacts))
        for row, x in zip(r.contacts, lat, strict=True):
            e = row.event
            if e.link not in links:
                continue
            out.append({"arena": r.case.arena, "seed": r.case.seed, "gait": r.case.gait, "t0": e.t0,
                        "duration_s": e.t1 - e.t0, "i0": e.link + 1, "side": e.side, "peak_n": e.peak_n,
                        "t": row.t, "force_n": row.force_n, "dtau_nm": list(row.dtau_nm),
                        "register_nm": list(row.register_nm), "categories": categories(e, r.events),
                        "latency_s": x})
    return out


def default_noise() -> LoadNoise:
    return load_noise()
