"""`oal analyze`: trial bags -> metrics per trial, tables across trials and gaits, a report.

Reads each bag (``bagio.read_bag``), decodes the mocap midline through
``midline_cloud.unpack_midline``, the body pose, ``gait_state`` and the joint
topics, and computes the metrics of :mod:`oal_tracking.trials.metrics`. The arena (post
centres and radius) comes from ``--arena`` or else from the trial's sidecar,
which stores the resolved layout. Times are the messages' header stamps
(mid-exposure for mocap), falling back to the receive time when a stamp is zero.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from oal_description.arena import ArenaConfigError, load_arena, parse_arena
from oal_description.robot import load_robot
from oal_gait.gaits.library import GaitLibraryError, TemplateShape, find_gait
from oal_gait.gaits.state_codec import RUNNING, STATUS_NAME, GaitStateError, decode_gait_state
from oal_tracking.midline_cloud import MidlineCloudError, unpack_midline
from oal_tracking.trials import metrics as M
from oal_tracking.trials.bagio import BagError, read_bag
from oal_tracking.trials.sidecar import SidecarError, read_sidecar

MIDLINE, POSE, GAIT_STATE = "/mocap/midline", "/mocap/body_pose", "/gait_state"
#: the closed-loop controller's decisions (layout: oal_control.decision_codec, a layer above this one;
#: the analysis reads the keys it draws: t, gait, direction, outcome of the status named "controller")
DECISIONS, DECISION_STATUS = "/controller/decisions", "controller"
JOINT_COMMANDS, JOINT_STATES = "/joint_commands", "/joint_states"
PARAMETERS = ("phi", "theta", "amplitude", "fs", "period_s")


class AnalysisError(ValueError):
    """A bag or arena cannot be analysed; the message names the file and the reason."""


@dataclass
class JointSeries:
    names: list[str]
    t: np.ndarray  # (F,)
    q: np.ndarray  # (F, J), NaN where a joint is missing from a message


@dataclass
class TrialData:
    """Everything decoded from one bag (times in s from the bag's first message)."""

    bag: Path
    t0_ns: int
    pose: M.PoseSeries
    gait_state: M.GaitStateSeries
    midline: M.MidlineSeries | None
    commands: JointSeries | None
    states: JointSeries | None
    gait: str | None
    gait_parameters: dict[str, Any]
    sidecar: dict[str, Any] | None
    warnings: list[str] = field(default_factory=list)
    decisions: list[Decision] = field(default_factory=list)


@dataclass(frozen=True)
class Decision:
    """A gait switch the controller made (accepted by the generator), for the trajectory picture."""

    t: float  # s from the bag's first message
    gait: str
    direction: int
    reason: str


def _decisions(msgs: list[tuple[int, Any]], t0: int, bag: Path) -> list[Decision]:
    out: list[Decision] = []
    for i, (recv, m) in enumerate(msgs):
        for st in m.status:
            if st.name != DECISION_STATUS:
                continue
            kv = {x.key: x.value for x in st.values}
            if kv.get("outcome") != "accepted":
                continue
            try:
                out.append(Decision((_stamp_ns(m, recv) - t0) / 1e9, kv["gait"], int(kv["direction"]),
                                    kv.get("reason", "")))
            except (KeyError, ValueError) as exc:
                raise AnalysisError(f"{bag}: {DECISIONS} message {i}: bad decision ({exc})") from None
    return sorted(out, key=lambda d: d.t)


def _stamp_ns(msg: Any, recv_ns: int) -> int:
    st = getattr(getattr(msg, "header", None), "stamp", None)
    if st is None:
        return recv_ns
    ns = int(st.sec) * 1_000_000_000 + int(st.nanosec)
    return ns if ns > 0 else recv_ns


def _yaw(q: Any) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _joint_series(msgs: list[tuple[int, Any]], names: Sequence[str], t0: int) -> JointSeries | None:
    if not msgs:
        return None
    q = np.full((len(msgs), len(names)), np.nan)
    col = {n: i for i, n in enumerate(names)}
    t = np.empty(len(msgs))
    for i, (recv, m) in enumerate(msgs):
        t[i] = (_stamp_ns(m, recv) - t0) / 1e9
        for n, p in zip(m.name, m.position, strict=False):
            j = col.get(n)
            if j is not None:
                q[i, j] = p
    order = np.argsort(t, kind="stable")
    return JointSeries(list(names), t[order], q[order])


def _gait_state(msgs: list[tuple[int, Any]], t0: int, bag: Path) -> tuple[M.GaitStateSeries, str | None]:
    rows = []
    gait = None
    for recv, m in msgs:
        for st in m.status:
            if st.name != STATUS_NAME:
                continue
            try:
                gs = decode_gait_state(st.values)
            except GaitStateError as exc:
                raise AnalysisError(f"{bag}: {exc}") from None
            rows.append(
                ((_stamp_ns(m, recv) - t0) / 1e9, gs.cycle, gs.phase, gs.state == RUNNING, gs.period_s)
            )
            gait = gs.gait or st.hardware_id or gait
    if not rows:
        raise AnalysisError(f"{bag}: gait_state has no status named {STATUS_NAME!r}")
    a = np.array(rows, dtype=float)
    order = np.argsort(a[:, 0], kind="stable")
    a = a[order]
    return M.GaitStateSeries(
        t=a[:, 0], cycle=a[:, 1].astype(int), phase=a[:, 2], running=a[:, 3] > 0.5, period_s=a[:, 4]
    ), gait


def load_trial(bag: str | Path, robot: Any) -> TrialData:
    """Decode one trial bag. Raises BagError / AnalysisError with the reason."""

    contents = read_bag(bag, topics=[MIDLINE, POSE, GAIT_STATE, JOINT_COMMANDS, JOINT_STATES, DECISIONS])
    contents.require(POSE, GAIT_STATE)
    p = contents.path
    warnings = []
    if contents.unfinished_segment:
        warnings.append("the recorder did not close the bag (killed?): data after its last flush is lost")
    all_ns = [ns for msgs in contents.messages.values() for ns, _ in msgs[:1]]
    t0 = min(all_ns)
    pose_msgs = contents.messages[POSE]
    t = np.array([(_stamp_ns(m, r) - t0) / 1e9 for r, m in pose_msgs])
    xy = np.array([[m.pose.position.x, m.pose.position.y] for _, m in pose_msgs], dtype=float)
    yaw = np.array([_yaw(m.pose.orientation) for _, m in pose_msgs])
    order = np.argsort(t, kind="stable")
    pose = M.PoseSeries(t[order], xy[order], yaw[order])
    gs, gait = _gait_state(contents.messages[GAIT_STATE], t0, p)
    midline = None
    ml_msgs = contents.messages.get(MIDLINE, [])
    if ml_msgs:
        marker_s = np.asarray(robot.marker_s_m, dtype=float)
        pts = np.empty((len(ml_msgs), marker_s.size, 2))
        tm = np.empty(len(ml_msgs))
        for i, (recv, m) in enumerate(ml_msgs):
            try:
                frame = unpack_midline(m)
            except MidlineCloudError as exc:
                raise AnalysisError(f"{p}: mocap/midline message {i}: {exc}") from None
            if frame.count != marker_s.size:
                raise AnalysisError(
                    f"{p}: mocap/midline message {i} has {frame.count} points, the robot "
                    f"description has {marker_s.size} markers"
                )
            pts[i] = frame.positions[:, :2]
            tm[i] = (_stamp_ns(m, recv) - t0) / 1e9
        order = np.argsort(tm, kind="stable")
        midline = M.MidlineSeries(tm[order], pts[order], marker_s)
    names = list(robot.yaw_joint_names)
    side = read_sidecar(p)
    params: dict[str, Any] = {}
    if side:
        gait = (side.get("gait") or {}).get("name") or gait
        params = dict((side.get("gait") or {}).get("parameters") or {})
        if side.get("end_time_ns") is None:
            warnings.append("sidecar has no end time: the recording did not finish normally")
        if side.get("aborted"):
            warnings.append(f"trial aborted: {side['aborted']}")
    return TrialData(
        bag=p,
        t0_ns=t0,
        pose=pose,
        gait_state=gs,
        midline=midline,
        commands=_joint_series(contents.messages.get(JOINT_COMMANDS, []), names, t0),
        states=_joint_series(contents.messages.get(JOINT_STATES, []), names, t0),
        gait=gait,
        gait_parameters=params,
        sidecar=side,
        warnings=warnings,
        decisions=_decisions(contents.messages.get(DECISIONS, []), t0, p),
    )


def trial_arena(data: TrialData, arena_file: str | Path | None, robot: Any) -> Any:
    """The arena of a trial: ``arena_file`` if given, else the layout in the sidecar, else None."""

    try:
        if arena_file:
            return load_arena(arena_file, robot=robot)
        layout = ((data.sidecar or {}).get("arena") or {}).get("layout")
        if layout:
            return parse_arena(layout, robot=robot, source=f"{data.bag}/trial.yaml: arena.layout")
    except ArenaConfigError as exc:
        raise AnalysisError(f"arena: {exc}") from None
    return None


def same_layout(a: Any, b: Any) -> bool:
    """Two arenas put the same posts (centres, radius) and walls in the same places (names aside)."""
    return bool(
        a.posts.shape == b.posts.shape
        and a.walls.shape == b.walls.shape
        and np.allclose(a.posts, b.posts, rtol=0.0, atol=1e-9)
        and np.allclose(a.walls, b.walls, rtol=0.0, atol=1e-9)
        and (not a.n_posts or abs(a.post_radius_m - b.post_radius_m) <= 1e-9)
    )


def arena_override(data: TrialData, given: Any, robot: Any, row: dict[str, Any]) -> dict[str, Any] | None:
    """What ``--arena`` changed against the arena the trial recorded (None: it recorded none).

    The trial is analysed with the recorded layout too, so the report shows both contact counts.
    """
    recorded = trial_arena(data, None, robot)
    if recorded is None:
        return None
    same = same_layout(given, recorded)
    out: dict[str, Any] = {
        "given": given.name,
        "recorded": recorded.name,
        "same_layout": same,
        "contacts": len(row["contacts"]),
        "contacts_with_recorded": len(row["contacts"]),
    }
    if not same:
        try:
            alt, _ = analyze_trial(replace(data, warnings=[]), robot, recorded)
            out["contacts_with_recorded"] = len(alt["contacts"])
        except AnalysisError as exc:
            out["contacts_with_recorded"] = None
            out["recorded_error"] = str(exc)
    return out


def override_text(o: dict[str, Any]) -> str:
    """One line saying what --arena changed (for the terminal and the report)."""
    head = f"--arena {o['given']} overrides the recorded arena {o['recorded']}"
    if o["same_layout"]:
        return f"{head} (the same layout)"
    n = o["contacts_with_recorded"]
    return (
        f"{head}, a different layout: {o['contacts']} contacts with {o['given']}, "
        f"{'-' if n is None else n} with the recorded {o['recorded']}"
    )


def expand_bags(paths: Sequence[str | Path]) -> list[str | Path]:
    """Each path as given, except a folder that is no bag but holds bags: its bags, sorted by name.

    A bag is a directory with ``metadata.yaml``; a folder with neither stays (and fails as no bag).
    """
    out: list[str | Path] = []
    for p in paths:
        d = Path(p)
        if d.is_dir() and not (d / "metadata.yaml").exists():
            inner = sorted(c for c in d.iterdir() if c.is_dir() and (c / "metadata.yaml").is_file())
            if inner:
                out.extend(inner)
                continue
        out.append(p)
    return out


def _recorded_abort(bag: str | Path) -> dict[str, Any]:
    """The ``aborted:`` reason (and completeness) a failed bag's sidecar recorded, when it can be read."""
    try:
        side = read_sidecar(bag) if Path(bag).is_dir() else None
    except SidecarError:
        return {}
    if not side:
        return {}
    out: dict[str, Any] = {}
    if side.get("aborted"):
        out["aborted"] = str(side["aborted"])
    if "complete" in side:
        out["complete"] = side["complete"]
    return out


def gait_parameter_values(gait: str | None, given: dict[str, Any]) -> dict[str, float]:
    """phi, theta, amplitude, ... of a trial: as recorded, else from the gait library template."""
    out = {k: float(v) for k, v in given.items() if k in PARAMETERS and isinstance(v, int | float)}
    if gait and not {"phi", "theta"} <= out.keys():
        try:
            shape = find_gait(gait).shape
            if isinstance(shape, TemplateShape):
                out.setdefault("phi", shape.phi)
                out.setdefault("theta", shape.theta)
                out.setdefault("amplitude", shape.amplitude)
        except (GaitLibraryError, KeyError, OSError):
            pass
    return out


def _trajectory(pose: M.PoseSeries, t0: float, t1: float, rate_hz: float = 10.0) -> dict[str, list[float]]:
    """Centroid and heading over the analysed cycles, resampled at ``rate_hz`` (for plots, tables)."""
    ok = np.all(np.isfinite(pose.xy), axis=1) & np.isfinite(pose.yaw)
    tq = np.arange(t0, t1 + 1e-9, 1.0 / rate_hz)
    if ok.sum() < 2 or tq.size == 0:
        return {"t_s": [], "x_m": [], "y_m": [], "heading_rad": []}
    t, xy, yaw = pose.t[ok], pose.xy[ok], np.unwrap(pose.yaw[ok])
    return {
        "t_s": [round(float(v), 4) for v in tq],
        "x_m": [round(float(v), 5) for v in np.interp(tq, t, xy[:, 0])],
        "y_m": [round(float(v), 5) for v in np.interp(tq, t, xy[:, 1])],
        "heading_rad": [round(float(v), 5) for v in np.interp(tq, t, yaw)],
    }


def _nan_to_none(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def analyze_trial(data: TrialData, robot: Any, arena: Any = None) -> tuple[dict[str, Any], M.TrialMetrics]:
    """The JSON-able result of one trial, and the metrics object (for plots)."""
    bl = robot.body_length_m
    kw: dict[str, Any] = {}
    if arena is not None and arena.n_posts:
        if data.midline is None:
            raise AnalysisError(
                f"{data.bag}: an arena with posts is given but the bag has no {MIDLINE} "
                "messages to find contacts from"
            )
        kw = {
            "midline": data.midline,
            "posts": arena.posts,
            "post_radius_m": arena.post_radius_m,
            "half_width_m": robot.width_m / 2.0,
            "head_joint_s_m": robot.yaw_joints[0].s_m,
            "link_cuts": np.array([j.s_m for j in robot.yaw_joints]),
        }
    try:
        res = M.trial_metrics(data.pose, data.gait_state, bl, **kw)
    except M.MetricsError as exc:
        raise AnalysisError(f"{data.bag}: {exc}") from None
    w0, w1 = res.cycles[0].t_start, res.cycles[-1].t_end
    sel = (data.pose.t >= w0) & (data.pose.t <= w1)
    xy = data.pose.xy[sel]
    yaw = np.unwrap(data.pose.yaw[sel]) if sel.any() else np.zeros(1)
    contacts = [c.to_dict() for c in res.contacts]
    with_posts = bool(kw)
    tracking = None
    if data.commands is not None and data.states is not None:
        try:
            rms = M.joint_tracking_rms(data.commands.t, data.commands.q, data.states.t, data.states.q)
            tracking = {n: _nan_to_none(float(v)) for n, v in zip(data.commands.names, rms, strict=True)}
        except M.MetricsError as exc:
            data.warnings.append(f"joint tracking: {exc}")
    out = {
        "bag": str(data.bag),
        "trial": (data.sidecar or {}).get("trial", data.bag.name),
        "gait": data.gait,
        "gait_parameters": gait_parameter_values(data.gait, data.gait_parameters),
        "arena": arena.name if arena is not None else None,
        "cycles": len(res.cycles),
        "cycle_times_s": [[c.t_start, c.t_end] for c in res.cycles],
        "period_s": res.period_s,
        "displacement_per_cycle_bl": float(np.mean(res.displacement_per_cycle_bl)),
        "displacement_each_cycle_bl": [float(x) for x in res.displacement_per_cycle_bl],
        "speed_bl_per_s": res.speed_bl_per_s,
        "forward_axis": [float(v) for v in res.forward_axis],
        "net_displacement_bl": float(np.hypot(*(xy[-1] - xy[0])) / bl) if len(xy) > 1 else 0.0,
        "heading_change_rad": float(yaw[-1] - yaw[0]),
        "trajectory": _trajectory(data.pose, w0, w1),
        "contact_fraction": res.contact_fraction,
        "contact_time_fraction": res.contact_time_fraction,
        "attack_angles_rad": res.attack_angles_rad,
        "mean_attack_angle_rad": float(np.mean(res.attack_angles_rad)) if res.attack_angles_rad else None,
        "contacts": contacts,
        "contact_counts": {
            k: sum(c["kind"] == k for c in contacts) for k in (M.BENEFICIAL, M.DETRIMENTAL, M.NEUTRAL)
        }
        if with_posts
        else None,
        "met_detrimental": res.met_detrimental if with_posts else None,
        "joint_tracking_rms_rad": tracking,
        "decisions": [{"t": d.t, "gait": d.gait, "direction": d.direction, "reason": d.reason}
                      for d in data.decisions],
        "warnings": data.warnings,
    }
    return out, res


def parameter_tables(rows: Sequence[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    """Performance vs each gait parameter that varies across the gaits (paper: vs phi, vs theta)."""
    by_gait: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        by_gait.setdefault(str(r["gait"]), []).append(r)
    tables: dict[str, list[dict[str, Any]]] = {}
    for param in ("phi", "theta", "amplitude"):
        values = {g: rs[0]["gait_parameters"].get(param) for g, rs in by_gait.items()}
        if any(v is None for v in values.values()) or len({round(v, 9) for v in values.values()}) < 2:
            continue
        table = []
        for g, rs in sorted(by_gait.items(), key=lambda kv: values[kv[0]]):
            table.append(
                {
                    "gait": g,
                    param: values[g],
                    **{m: M.mean_std_n(r.get(m) for r in rs) for m in M.SUMMARY_METRICS},
                }
            )
        tables[param] = table
    return tables


def analyze(
    bags: Sequence[str | Path],
    arena_file: str | Path | None = None,
    robot_file: str | Path | None = None,
    progress: Callable[[str], None] | None = None,
) -> tuple[dict[str, Any], list[tuple[TrialData, Any, Any]]]:
    """Analyse bags; returns the JSON result and (data, metrics, arena) per bag for the report.

    A bag that cannot be analysed does not stop the others: it is listed in ``result["failed"]``
    with its error (which names the file) and the ``aborted:`` reason its sidecar recorded. A
    folder that holds bags stands for its bags. With ``arena_file``, each row's
    ``arena_override`` compares it with the recorded arena. ``progress`` gets a line per bag.
    """
    if not bags:
        raise AnalysisError("no bags given")
    bags = expand_bags(bags)
    robot = load_robot(robot_file)
    if arena_file:  # one arena for every bag: a bad file is an error of the command, not of a bag
        try:
            load_arena(arena_file, robot=robot)
        except ArenaConfigError as exc:
            raise AnalysisError(f"arena: {exc}") from None
    rows, kept, failed = [], [], []
    for k, b in enumerate(bags, 1):
        if progress is not None:
            progress(f"[{k}/{len(bags)}] {b}")
        try:
            data = load_trial(b, robot)
            arena = trial_arena(data, arena_file, robot)
            row, res = analyze_trial(data, robot, arena)
            if arena_file:
                over = arena_override(data, arena, robot, row)
                row["arena_override"] = over
        except (BagError, AnalysisError, SidecarError) as exc:
            text = str(exc)
            failed.append(
                {"bag": str(b), "error": text if str(b) in text else f"{b}: {text}", **_recorded_abort(b)}
            )
            continue
        rows.append(row)
        kept.append((data, res, arena))
    flags = [r["met_detrimental"] for r in rows if r["met_detrimental"] is not None]
    result = {
        "bags": rows,
        "failed": failed,
        "p_detrimental": M.p_detrimental(flags) if flags else None,
        "summary": {"by_gait": M.summarize(rows), "by_parameter": parameter_tables(rows)},
        "definitions": {
            "displacement_per_cycle_bl": "mean over complete cycles of the centroid displacement along "
            "the mean heading, body lengths",
            "contact_fraction": "tau/T: mean contact-interval duration over the gait period",
            "attack_angle": "acute angle between head link axis and the direction of travel at the end of "
            "a contact (rad)",
            "classification": "mean push share n.f over a contact: > sin(30 deg) beneficial, "
            "< -sin(30 deg) detrimental, else neutral",
            "p_detrimental": "fraction of trials with at least one detrimental contact",
        },
        "body_length_m": robot.body_length_m,
    }
    return result, kept


__all__ = [
    "AnalysisError",
    "BagError",
    "analyze",
    "analyze_trial",
    "expand_bags",
    "load_trial",
    "override_text",
    "trial_arena",
]
