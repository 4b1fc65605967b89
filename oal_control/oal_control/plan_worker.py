"""The look-ahead's worker process: the predictor off the controller node's executor (issue 20).

A look-ahead decision costs seconds of CPU-bound Python (the quasi-static world's solves), which in a
thread would hold the GIL against the node's timers and subscriptions; so one worker process holds the
predictor (loaded by name from the ``oal.predictors`` entry points, as the node would) and answers one
:class:`~oal_control.lookahead.LookaheadJob` at a time over a pipe. The node polls it from its timer
(never blocks on it). The child ignores SIGINT (the node stops it: ``close``), exits on the pipe's end
(its parent gone) and is joined, so no zombie is left. Design: docs/closed-loop.md.
"""

from __future__ import annotations

import contextlib
import math
import multiprocessing
import signal
import time
from dataclasses import dataclass, replace
from multiprocessing.connection import Connection

from oal_control.controller import Controller, wrap_cycles
from oal_control.decision import GaitRequest
from oal_control.lookahead import LookaheadError, LookaheadJob, Prediction, load_predictor
from oal_control.plan_log import PlanLog
from oal_description.arena import Arena
from oal_description.robot import Robot


def rebase_job(job: LookaheadJob, t_sensed: float | None, max_lag_s: float) -> LookaheadJob:
    """The job's state dated when its perception was measured (``t_sensed``, up to ``max_lag_s`` before the
    decision; else the job as it is), its t_apply kept: the gait's phase taken back by the lag and the
    latency made longer by it. The node decides at its timer tick after the midline's stamp, with the
    generator's clock run on to then; the batch loop sees body and clock at one instant. Dated so, the
    predictor starts from a shape and a phase of the same instant, as in batch."""
    st = job.state
    if t_sensed is None or not 0.0 < st.t - t_sensed <= max_lag_s:
        return job
    lag = st.t - t_sensed
    phase = wrap_cycles(st.gait_phase - st.direction * lag / st.period_s)
    state = replace(st, t=float(t_sensed), gait_phase=phase)
    return replace(job, state=state, delay_s=job.delay_s + lag)


class PlanWorkerError(RuntimeError):
    """The worker process did not start, or died; one line says what."""


@dataclass(frozen=True)
class PlanResult:
    """A finished job: its id, the predictions (one per candidate), the CPU and wall time it took in the
    worker (s), and an error line instead of predictions when the predictor failed."""

    job_id: int
    predictions: list[Prediction]
    cpu_s: float
    wall_s: float
    error: str = ""


def _serve(conn: Connection, name: str, robot: Robot, post_map: Arena) -> None:
    """The worker's loop: load the predictor, say ready (its horizon), answer jobs until None or EOF."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the node ends us (close), not the terminal's Ctrl-C
    try:
        predictor = load_predictor(name, robot, post_map)
    except LookaheadError as exc:
        conn.send(("error", str(exc)))
        return
    conn.send(("ready", float(predictor.horizon_cycles)))
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return  # the node is gone
        if msg is None:
            return
        job_id, job = msg
        c0, w0 = time.process_time(), time.perf_counter()
        try:
            preds, err = predictor.predict(job.state, job.candidates, delay_s=job.delay_s), ""
        except Exception as exc:  # noqa: BLE001 - reported to the node as one line, the worker goes on
            preds, err = [], f"{type(exc).__name__}: {exc}"
        conn.send(("result", PlanResult(job_id, preds, time.process_time() - c0,
                                        time.perf_counter() - w0, err)))


class PlanWorker:
    """One worker process holding the predictor; ``submit`` a job, ``poll`` for its result."""

    def __init__(self, predictor: str, robot: Robot, post_map: Arena, *,
                 start_timeout_s: float = 120.0) -> None:
        ctx = multiprocessing.get_context("spawn")  # a fresh interpreter: no fork of rclpy's threads
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_serve, args=(child, predictor, robot, post_map),
                                 name="lookahead-planner", daemon=True)
        self._proc.start()
        child.close()
        self._busy: int | None = None
        self._next_id = 0
        if not self._conn.poll(start_timeout_s):
            self.close()
            raise PlanWorkerError(f"look-ahead worker: predictor {predictor!r} not ready after "
                                  f"{start_timeout_s:g} s")
        try:
            kind, value = self._conn.recv()
        except (EOFError, OSError):
            self.close()
            raise PlanWorkerError("look-ahead worker: the process ended while starting") from None
        if kind != "ready":
            self.close()
            raise PlanWorkerError(f"look-ahead worker: {value}")
        self.horizon_cycles = float(value)

    @property
    def pid(self) -> int | None:
        return self._proc.pid

    @property
    def busy(self) -> bool:
        """A job is being planned (one at a time)."""
        return self._busy is not None

    def alive(self) -> bool:
        return self._proc.is_alive()

    def submit(self, job: LookaheadJob) -> int:
        """Hand ``job`` to the worker (not busy); its id."""
        if self._busy is not None:
            raise PlanWorkerError(f"look-ahead worker: job {self._busy} is still being planned")
        if not self._proc.is_alive():
            raise PlanWorkerError(f"look-ahead worker: the process ended (exit code {self._proc.exitcode})")
        self._next_id += 1
        try:
            self._conn.send((self._next_id, job))
        except (BrokenPipeError, OSError) as exc:
            raise PlanWorkerError(f"look-ahead worker: cannot hand the job over: {exc}") from None
        self._busy = self._next_id
        return self._next_id

    def poll(self, timeout_s: float = 0.0) -> PlanResult | None:
        """The finished job's result, or None (not finished; never blocks longer than timeout_s)."""
        if self._busy is None:
            return None
        try:
            if not self._conn.poll(timeout_s):
                if not self._proc.is_alive():
                    self._busy = None
                    raise PlanWorkerError(f"look-ahead worker: the process ended (exit code "
                                          f"{self._proc.exitcode}) while planning")
                return None
            kind, value = self._conn.recv()
        except (EOFError, OSError):
            self._busy = None
            raise PlanWorkerError("look-ahead worker: the process ended while planning") from None
        assert kind == "result" and isinstance(value, PlanResult)
        self._busy = None
        return value

    def close(self, timeout_s: float = 3.0) -> None:
        """Stop the worker (ask; terminate when it is planning or does not end; then kill) and reap it."""
        with contextlib.suppress(BrokenPipeError, OSError):
            self._conn.send(None)
        if self._busy is None:  # idle: it reads the None at once; a plan would run on for seconds
            self._proc.join(timeout_s)
        if self._proc.is_alive():
            self._proc.terminate()
            self._proc.join(timeout_s)
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join()
        self._conn.close()


class DeferredLookahead:
    """The node's side of an asynchronous look-ahead (plain Python, so tests drive it without ROS):
    hand a decision point's snapshot to the worker, collect the plan, drop it when it comes after its
    t_apply (more than ``tick_s``, the node's own timer period, late), hold the chosen request until the
    generator's clock reaches t_apply. Each method returns the warning line it has to say, if any."""

    def __init__(self, worker: PlanWorker, ctrl: Controller, tick_s: float, *,
                 plan_log: PlanLog | None = None) -> None:
        self.worker, self.ctrl, self.tick_s = worker, ctrl, float(tick_s)
        self.plan_log = plan_log  # every finished plan's state and predictions (oal_control.plan_log)
        self.job: tuple[int, LookaheadJob] | None = None  # the plan in the worker
        # the job as the worker plans it (its state dated when perceived: rebase_job) and the clock at the
        # decision (Controller.clock_cycles), for the plan log; self.job keeps the decision's own
        self._planned: LookaheadJob | None = None
        self._clock = math.nan
        self.ready: GaitRequest | None = None  # a chosen request waiting for its t_apply
        self.plans = self.late = self.busy_skips = self.errors = 0
        self.cpu_s = self.wall_s = 0.0  # the last plan's, in the worker
        self.decision_ms = 0.0  # the last decision on the node's thread: snapshot + hand-off + choice
        self.late_line = ""

    @property
    def waiting(self) -> bool:
        """A plan in the worker or a request held for its t_apply: decision points are skipped."""
        return self.job is not None or self.ready is not None

    def skip(self, t: float) -> str | None:
        """A decision point while waiting: passed (the controller's ``skip``), counted and said."""
        if not self.ctrl.skip():
            return None
        self.busy_skips += 1
        what = (f"still planning the decision of t={self.job[1].t:.2f} s" if self.job is not None else
                f"a switch waits for t={self.ready.apply_at:.2f} s" if self.ready is not None else "busy")
        return f"look-ahead {what}: decision point t={t:.2f} s skipped"

    def hand_off(self, job: LookaheadJob, c0: float) -> str | None:
        """Give ``job`` to the worker (c0: perf_counter when the decision began); one plan at a time: a
        decision point that finds the worker planning is skipped (said)."""
        if self.job is not None:
            self.busy_skips += 1
            return (f"look-ahead still planning the decision of t={self.job[1].t:.2f} s: decision point "
                    f"t={job.t:.2f} s skipped")
        planned = rebase_job(job, self.ctrl.sensed_t, self.ctrl.settings.stale_s)
        try:
            self.job = (self.worker.submit(planned), job)
            self._planned, self._clock = planned, self.ctrl.clock_cycles
        except PlanWorkerError as exc:
            self.errors += 1
            return str(exc)
        self.decision_ms = 1e3 * (time.perf_counter() - c0)
        return None

    def collect(self, now: float) -> str | None:
        """A finished plan: its request held for t_apply (``due``), or dropped when late (said)."""
        try:
            result = self.worker.poll()
        except PlanWorkerError as exc:
            self.job = None
            self.errors += 1
            return str(exc)
        if result is None or self.job is None:
            return None
        job_id, job = self.job
        self.job = None
        self.plans += 1
        self.cpu_s, self.wall_s = result.cpu_s, result.wall_s
        if result.error or result.job_id != job_id:
            self.errors += 1
            return f"look-ahead plan of t={job.t:.2f} s failed: {result.error or 'an answer to another job'}"
        if self.plan_log is not None and self._planned is not None:
            self.plan_log.write(self._planned, result.predictions, cpu_s=result.cpu_s, wall_s=result.wall_s,
                                t_decided=job.t, clock_cycles=self._clock)
        late = now - job.t_apply
        if late > self.tick_s:
            self.late += 1
            self.late_line = f"look-ahead late by {late:.2f} s, plan dropped"
            return (f"{self.late_line} (decided t={job.t:.2f} s, apply t={job.t_apply:.2f} s, planned in "
                    f"{result.wall_s:.2f} s wall, {result.cpu_s:.2f} s CPU)")
        c0 = time.perf_counter()
        self.ready = self.ctrl.complete(job, result.predictions, self.worker.horizon_cycles)
        self.decision_ms += 1e3 * (time.perf_counter() - c0)
        return None

    def due(self, now: float) -> GaitRequest | None:
        """The held request once the clock reached its t_apply, to within one node tick (then no longer
        held): the tick that sees the decision point at t_apply sends it first, as the batch applies it
        before deciding there."""
        if self.ready is not None and now >= self.ready.apply_at - self.tick_s:
            req, self.ready = self.ready, None
            return req
        return None

    def status(self, period_s: float | None) -> dict[str, str]:
        """Diagnostics key/values: the latency, the plans' counts and times, what waits."""
        lat = self.ctrl.settings.delay_cycles * (math.nan if period_s is None else period_s)
        return {
            "planning_latency_s": f"{lat:.3f}", "plans": str(self.plans),
            "plans_late_dropped": str(self.late), "plans_skipped_busy": str(self.busy_skips),
            "plan_errors": str(self.errors), "plan_cpu_s": f"{self.cpu_s:.3f}",
            "plan_wall_s": f"{self.wall_s:.3f}", "decision_ms": f"{self.decision_ms:.1f}",
            "planning": "yes" if self.job is not None else "no", "last_late": self.late_line,
            "pending_apply_t": "" if self.ready is None else f"{self.ready.apply_at:.3f}",
        }
