"""Recorded look-ahead jobs (issue 20): read a job file, replay it, compare with its predictions.

A job is one ``QuasiStaticPredictor.predict`` call of a closed-loop trial: the perceived state, the
candidates, the planning latency, and the predictions made then. Replaying a trial's jobs in order
with one predictor (as the trial ran them) must give the same predictions bit for bit: the world's
step programs keep their solvers between steps, so a prediction depends on what the predictor
solved before (at the level of the solver's rounding), and the replay keeps that order. The job
file's format and provenance are in the file (tests/data/lookahead_jobs.json).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from oal_control.lookahead import Candidate, PlanState, Prediction
from oal_description.arena import load_arena
from oal_description.robot import Robot
from oal_sim.lookahead import QuasiStaticPredictor


@dataclass(frozen=True)
class Job:
    """One recorded predict call and the predictions it returned."""

    arena: str
    seed: int
    state: PlanState
    candidates: list[Candidate | None]
    delay_s: float
    predictions: list[Prediction]


@dataclass(frozen=True)
class Replayed:
    """A job replayed: the predictions, their largest difference from the recorded ones, the cost."""

    job: Job
    predictions: list[Prediction]
    max_diff: float  # largest |difference| of forward_bl (BL) or turn_rad (rad); inf if jammed differs
    cpu_s: float
    wall_s: float
    solves: int


def load_jobs(path: str | Path) -> list[Job]:
    """The jobs of a job file, trial by trial in their recorded order."""
    doc = json.loads(Path(path).read_text())
    jobs = []
    for trial in doc["trials"]:
        posts = np.asarray(trial["posts"], dtype=float).reshape(-1, 2)
        for j in trial["jobs"]:
            s = j["state"]
            state = PlanState(t=s["t"], period_s=s["period_s"], pose=np.asarray(s["pose"], dtype=float),
                              shape=np.asarray(s["shape"], dtype=float), gait=s["gait"],
                              gait_phase=s["gait_phase"], direction=s["direction"], posts=posts)
            cands = [None if c is None else Candidate(c[0], c[1], c[2]) for c in j["candidates"]]
            preds = [Prediction(float(f), float(t), bool(jam)) for f, t, jam in j["predictions"]]
            jobs.append(Job(trial["arena"], int(trial["seed"]), state, cands, float(j["delay_s"]), preds))
    return jobs


def prediction_diff(a: list[Prediction], b: list[Prediction]) -> float:
    """Largest |difference| between two prediction lists (inf if their lengths or jam flags differ)."""
    if len(a) != len(b) or any(x.jammed != y.jammed for x, y in zip(a, b, strict=True)):
        return math.inf
    return max((max(abs(x.forward_bl - y.forward_bl), abs(x.turn_rad - y.turn_rad))
                for x, y in zip(a, b, strict=True)), default=0.0)


def replay(robot: Robot, jobs: list[Job]) -> list[Replayed]:
    """Replay the jobs in order with one predictor per trial (a new one when the arena or seed changes)."""
    out: list[Replayed] = []
    predictor: QuasiStaticPredictor | None = None
    trial: tuple[str, int] | None = None
    for job in jobs:
        if predictor is None or trial != (job.arena, job.seed):
            trial = (job.arena, job.seed)
            predictor = QuasiStaticPredictor(robot, load_arena(job.arena, robot, seed=job.seed))
        s0 = predictor.solves
        w0, c0 = time.perf_counter(), time.process_time()
        preds = predictor.predict(job.state, job.candidates, delay_s=job.delay_s)
        cpu, wall = time.process_time() - c0, time.perf_counter() - w0
        out.append(Replayed(job, preds, prediction_diff(preds, job.predictions), cpu, wall,
                            predictor.solves - s0))
    return out
