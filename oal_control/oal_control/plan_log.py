"""The look-ahead's plan log: each plan's state, candidates and predictions as one JSON line (issue 20).

The controller node (its worker's plans) and the batch closed loop (its predictor's) write the same
record, so a ROS run's plans can be laid beside the batch run's at the same decision point: the time,
the generator's gait and phase, the perceived pose and shape, the posts, what each candidate was
predicted to do (``oal demo --controller ... --planner lookahead`` writes both into its run folder;
``compare_first_plans`` says where they differ). A debugging record: off unless a file is named.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import numpy as np

from oal_control.lookahead import Candidate, LookaheadJob, PlanState, Prediction, Predictor

if TYPE_CHECKING:
    from oal_control.controller import Controller


class PlanLogError(ValueError):
    """A plan log that cannot be written or read; one line says which file and why."""


def plan_record(job: LookaheadJob, predictions: list[Prediction], *, source: str, cpu_s: float = math.nan,
                wall_s: float = math.nan, t_decided: float | None = None,
                clock_cycles: float = math.nan) -> dict[str, Any]:
    """One plan as a JSON-ready dict: the job's state (t: when it was perceived, t_apply, gait, phase, pose,
    shape, posts), its candidates and their predictions. ``t_decided``: when the controller decided (the
    node: its timer tick, after the midline's stamp; None = at t, as in the batch loop); ``clock_cycles``:
    the generator's cycle clock at the decision (Controller.clock_cycles), the time node and batch share."""
    st = job.state

    def cand(c: Candidate | None) -> list[Any] | None:
        return None if c is None else [c.gait, c.phase, c.direction]

    return {
        "source": source, "tick": job.tick, "clock_cycles": clock_cycles, "t": st.t, "t_apply": job.t_apply,
        "delay_s": job.delay_s,
        "t_decided": st.t if t_decided is None else float(t_decided), "period_s": st.period_s,
        "gait": st.gait, "gait_phase": st.gait_phase, "direction": st.direction,
        "pose": [float(v) for v in st.pose], "shape": [float(v) for v in st.shape],
        "posts": np.asarray(st.posts, dtype=float).reshape(-1, 2).tolist(),
        "blend_from": None if st.blend_from is None else [st.blend_from.gait, st.blend_from.gait_phase,
                                                          st.blend_from.direction, st.blend_from.t],
        "candidates": [cand(c) for c in job.candidates],
        "forward_bl": [p.forward_bl for p in predictions], "turn_rad": [p.turn_rad for p in predictions],
        "jammed": [bool(p.jammed) for p in predictions], "cpu_s": cpu_s, "wall_s": wall_s,
    }


class PlanLog:
    """Appends plan records to a JSON-lines file (opened, its folder made, at once: PlanLogError)."""

    def __init__(self, path: str | Path, source: str) -> None:
        self.path, self.source = Path(path), source
        self.written = 0
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh: IO[str] | None = open(self.path, "a", buffering=1)  # noqa: SIM115 - closed by close()
        except OSError as exc:
            raise PlanLogError(f"plan log {self.path}: cannot write: {exc}") from None

    def write(self, job: LookaheadJob, predictions: list[Prediction], *, cpu_s: float = math.nan,
              wall_s: float = math.nan, t_decided: float | None = None,
              clock_cycles: float = math.nan) -> None:
        if self._fh is None:
            raise PlanLogError(f"plan log {self.path}: written after close")
        rec = plan_record(job, predictions, source=self.source, cpu_s=cpu_s, wall_s=wall_s,
                          t_decided=t_decided, clock_cycles=clock_cycles)
        self._fh.write(json.dumps(rec) + "\n")
        self.written += 1

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None


def read_plan_log(path: str | Path) -> list[dict[str, Any]]:
    """The records of a plan log, in order (PlanLogError on a missing file or a bad line)."""
    p = Path(path)
    try:
        lines = p.read_text().splitlines()
    except OSError as exc:
        raise PlanLogError(f"plan log {p}: cannot read: {exc}") from None
    out = []
    for k, line in enumerate(lines, 1):
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError as exc:
            raise PlanLogError(f"plan log {p}, line {k}: not JSON: {exc}") from None
    return out


class LoggedPredictor:
    """A predictor whose every prediction is also written to a plan log (the batch loop's side); the
    record's tick and clock are the controller's (``controller``, set once it is made)."""

    def __init__(self, inner: Predictor, log: PlanLog) -> None:
        self.inner, self.log = inner, log
        self.horizon_cycles = inner.horizon_cycles
        self.controller: Controller | None = None

    @property
    def solves(self) -> int:
        return int(getattr(self.inner, "solves", 0))

    def predict(self, state: PlanState, candidates: list[Candidate | None], *,
                delay_s: float = 0.0) -> list[Prediction]:
        c0, w0 = time.process_time(), time.perf_counter()
        preds = self.inner.predict(state, candidates, delay_s=delay_s)
        ctrl = self.controller
        tick = -1 if ctrl is None or ctrl.tick is None else ctrl.tick
        job = LookaheadJob(state=state, candidates=list(candidates), delay_s=delay_s, tick=tick)
        self.log.write(job, preds, cpu_s=time.process_time() - c0, wall_s=time.perf_counter() - w0,
                       clock_cycles=math.nan if ctrl is None else ctrl.clock_cycles)
        return preds


def compare_plans(a: dict[str, Any], b: dict[str, Any]) -> dict[str, Any]:
    """Where two plan records differ: time and phase (cycles of the gait's clock, relative to each
    one's own cycle start), pose (mm, rad), shape (rad, the largest joint), the prediction of staying
    and the chosen candidate's. Times are compared as the gait's phase: the node's clock is wall time,
    the batch's starts at cycle 0."""
    def best(r: dict[str, Any]) -> tuple[int, float]:
        fw = r["forward_bl"]
        k = int(np.argmax(fw[1:])) + 1 if len(fw) > 1 else 0
        return k, float(fw[k])

    pa, pb = np.asarray(a["pose"]), np.asarray(b["pose"])
    ka, fa = best(a)
    kb, fb = best(b)
    lag = (a["t_decided"] - a["t"], b["t_decided"] - b["t"])
    return {
        "gait": (a["gait"], b["gait"]),
        "gait_phase": (a["gait_phase"], b["gait_phase"]),
        "gait_phase_diff_cycles": math.remainder(a["gait_phase"] - b["gait_phase"], 1.0),
        "sensed_lag_s": lag,
        "pose_diff_mm": (1e3 * float(np.hypot(*(pa[:2] - pb[:2])))),
        "heading_diff_rad": math.remainder(float(pa[2] - pb[2]), 2 * math.pi),
        "shape_diff_rad": float(np.max(np.abs(np.asarray(a["shape"]) - np.asarray(b["shape"])))),
        "posts": (len(a["posts"]), len(b["posts"])),
        "stay_bl": (a["forward_bl"][0], b["forward_bl"][0]),
        "best": ((a["candidates"][ka], fa), (b["candidates"][kb], fb)),
    }
