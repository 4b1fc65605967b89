"""Proprioceptive perception: which link touches a post, and on which side, from the yaw servos alone.

Per joint_states update: the joint torques are estimated from the present load (the AX-12A's inferred
drive output, N m) and from the position lag behind the goal through the servo's compliance law, fused by
their variances. The quasi-static model (perception.statics) predicts the torques the same shape change
needs on free ground and with a post holding each link at one of a few points (the paper's V1 model); a
contact is sensed when the free-ground prediction misses the measured torques by more than their noise
(chi-square on the joints) and a held-link hypothesis explains most of the miss with a post force that
pushes the body away from a post; the link, and the side the post must be on, are those of the best
hypothesis, reported once it holds for ``confirm`` consecutive updates. Model, figures, limits:
docs/perception.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from oal_control.perception.statics import GroundStatics, Shape
from oal_control.perception.types import Percept, SensedContact
from oal_description.robot import Robot

#: AX-12A position resolution (rad per tick): 300 degrees over 1023 ticks (e-manual).
RAD_PER_TICK = math.radians(300.0) / 1023.0


class ProprioError(ValueError):
    """Bad input to proprioceptive perception (shape, non-finite, load out of range); one clear line."""


@dataclass(frozen=True)
class ProprioSettings:
    """Noise figures and thresholds of proprioceptive contact sensing (SI; docs/perception.md)."""

    load_sd_nm: float = 0.0136  # present load: noise 8, offset 4 units of 1.5/1023 N m (servo_load.yaml)
    model_sd_nm: float = 0.01  # quasi-static free-ground prediction error (measured: docs/perception.md)
    chi2_free: float = 40.0  # sum over joints of (residual / sd)^2 beyond which free ground is rejected
    chi2_floor: float | None = None  # hypotheses computed above this (default chi2_free; lower for replays)
    explained: float = 0.3  # a hypothesis must leave at most this fraction of the free residual
    min_force_n: float = 0.3  # the smallest post force believed (N)
    confirm: int = 3  # updates of the last ``window`` a contact must be in before it is reported
    window: int = 4
    second_post: float = 0.5  # a second post must cut the best single-post chi-square by this factor
    pair_candidates: int = 6  # more posts are sought among this many best single-post points
    max_posts: int = 1  # the most posts a hypothesis holds (more: more detections, more false alarms)
    stale_s: float = 0.25  # joint states older than this: valid=False
    min_rate_rad_s: float = 0.05  # commanded shape speed below which torques carry no contact information
    points_per_link: int = 3  # contact points tried along each link

    def __post_init__(self) -> None:
        for name in ("load_sd_nm", "model_sd_nm", "chi2_free", "chi2_floor", "explained", "min_force_n",
                     "stale_s", "min_rate_rad_s", "second_post"):
            v = getattr(self, name)
            if v is None and name == "chi2_floor":
                continue
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
                raise ProprioError(f"proprio settings: {name} must be a finite number >= 0, got {v!r}")
        for name in ("confirm", "window", "points_per_link", "pair_candidates", "max_posts"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ProprioError(f"proprio settings: {name} must be an integer >= 1, got {v!r}")
        if self.chi2_floor is not None and self.chi2_floor > self.chi2_free:
            raise ProprioError(f"proprio settings: chi2_floor {self.chi2_floor} must not exceed chi2_free "
                               f"{self.chi2_free}")


@dataclass(frozen=True)
class Hypothesis:
    """The best explanation of one update's torques (for diagnostics and the detection benchmark)."""

    links: tuple[int, ...]  # () = free ground
    sides: tuple[int, ...]
    chi2_free: float  # of the free-ground prediction
    chi2: float  # of this hypothesis
    force_n: tuple[float, ...]  # each post's force along its link's left normal
    points: tuple[int, ...] = ()  # indices of the candidate points held (ProprioPerception's grid)


@dataclass(frozen=True)
class Evidence:
    """What one update's torques say: free ground's chi-square, the best hypotheses with 1, 2, ... posts."""

    chi2_free: float
    best: tuple[Hypothesis, ...] = ()


NO_CONTACT: tuple[int, ...] = ()
#: Twice the chi-square expected of noise alone on the six joints: a fit this good needs no more posts.
NOISE_CHI2 = 12.0


def decide(ev: Evidence, s: ProprioSettings) -> Hypothesis:
    """The contacts an update's evidence supports: none unless free ground is rejected (chi2_free) and a
    hypothesis explains the residual (its chi-square at most ``explained`` of free ground's); one more post
    only if it cuts the chi-square by ``second_post``; posts weaker than ``min_force_n`` are not believed."""
    none = Hypothesis(NO_CONTACT, NO_CONTACT, ev.chi2_free, ev.chi2_free, ())
    if ev.chi2_free <= s.chi2_free or not ev.best:
        return none
    best = ev.best[0]
    for more in ev.best[1: s.max_posts]:
        if more.chi2 >= s.second_post * best.chi2:
            break
        best = more
    if best.chi2 > s.explained * ev.chi2_free or min(abs(f) for f in best.force_n) < s.min_force_n:
        return none
    return best


class ContactTracker:
    """Reports a (link, side) once it is in ``confirm`` of the last ``window`` decided hypotheses and keeps
    it while it is in any of them (hysteresis against a hypothesis flickering between updates)."""

    def __init__(self, confirm: int, window: int) -> None:
        self.confirm, self.window = confirm, window
        self._history: list[set[tuple[int, int]]] = []
        self.reported: dict[tuple[int, int], SensedContact] = {}

    def reset(self) -> None:
        self._history, self.reported = [], {}

    def update(self, t: float, hyp: Hypothesis) -> tuple[SensedContact, ...]:
        self._history.append(set(zip(hyp.links, hyp.sides, strict=True)))
        del self._history[: -self.window]
        counts: dict[tuple[int, int], int] = {}
        for keys in self._history:
            for k in keys:
                counts[k] = counts.get(k, 0) + 1
        kept = {k: c for k, c in self.reported.items() if counts.get(k, 0) > 0}
        for k, n in counts.items():
            if n >= self.confirm and k not in kept:
                kept[k] = SensedContact(link=k[0], side=k[1], post=None, t=t)
        self.reported = kept
        return self.contacts

    @property
    def contacts(self) -> tuple[SensedContact, ...]:
        return tuple(sorted(self.reported.values(), key=lambda c: c.link))


class ProprioPerception:
    """``update(t, commanded, position, load) -> Percept`` of the yaw servos (rad, rad, N m; head to tail)."""

    def __init__(self, robot: Robot, settings: ProprioSettings | None = None,
                 statics: GroundStatics | None = None) -> None:
        self.robot = robot
        self.settings = settings or ProprioSettings()
        self.statics = statics or GroundStatics(robot)
        a = robot.actuator
        self.n_yaw = len(robot.yaw_joints)
        self.full_scale_nm = a.stall_torque_nm * a.supply_voltage_v / a.rated_voltage_v
        self.tau_limit_nm = a.torque_limit_nm
        self.margin_rad = a.margin_rad
        self.slope_rad = a.slope_rad
        self.punch_nm = 0.0  # robot.yaml's servo law has none (the simulator's "ax12a")
        ll = self.statics.chain.link_lengths
        k = self.settings.points_per_link
        frac = 0.5 - (np.arange(k) + 0.5) / k  # contact points evenly along each link
        self._links = np.repeat(np.arange(ll.size), k)
        self._var = self.settings.load_sd_nm ** 2 + self.settings.model_sd_nm ** 2
        self._points = (ll[:, None] * frac[None, :]).reshape(-1)
        self._prev: tuple[float, np.ndarray] | None = None
        self.tracker = ContactTracker(self.settings.confirm, self.settings.window)
        self.last: Hypothesis | None = None
        self.last_evidence: Evidence | None = None
        self.last_kind = "reset"  # what the last update did: "reset" | "keep" | "evidence" (for replays)

    def set_compliance(self, torque_limit_nm: float, margin_rad: float, slope_rad: float,
                       punch_nm: float = 0.0) -> None:
        """The servos' current output law (a compliance preset changes it): torque limit, margin, slope and
        punch (the output jumps to the punch beyond the margin, then rises over the slope to the limit)."""
        values = (("torque_limit_nm", torque_limit_nm), ("margin_rad", margin_rad), ("slope_rad", slope_rad),
                  ("punch_nm", punch_nm))
        for name, v in values:
            if not (math.isfinite(v) and v >= 0):
                raise ProprioError(f"proprio compliance: {name} must be finite and >= 0, got {v!r}")
        self.tau_limit_nm, self.margin_rad, self.slope_rad = torque_limit_nm, margin_rad, slope_rad
        self.punch_nm = min(punch_nm, torque_limit_nm)

    def _vector(self, x: np.ndarray, name: str) -> np.ndarray:
        v = np.asarray(x, dtype=float)
        if v.shape != (self.n_yaw,):
            raise ProprioError(f"proprio perception: {name} must have {self.n_yaw} yaw joint values "
                               f"(head to tail), got shape {v.shape}")
        if not np.all(np.isfinite(v)):
            raise ProprioError(f"proprio perception: {name} contains NaN or infinite values: {v.tolist()}")
        return v

    def _check_load(self, load: np.ndarray) -> None:
        limit = self.full_scale_nm * (1.0 + 1e-9) + 1e-12
        bad = np.flatnonzero(np.abs(load) > limit)
        if bad.size:
            j = int(bad[0])
            raise ProprioError(
                f"proprio perception: load of yaw joint {j + 1} ({self.robot.yaw_joints[j].name}) is "
                f"{load[j]:+.4g} N m, beyond the AX-12A present load's full scale +-{self.full_scale_nm:g} "
                f"N m (1023 units of 1/1023)")

    def lag_torque(self, commanded: np.ndarray, position: np.ndarray) -> np.ndarray:
        """The servo torque its position lag implies: dead zone of the margin, punch, rise over the slope to
        the limit (N m; the servo law of docs/compliance.md)."""
        e = commanded - position
        over = np.maximum(np.abs(e) - self.margin_rad, 0.0)
        frac = np.minimum(over / self.slope_rad, 1.0) if self.slope_rad > 0 else (over > 0).astype(float)
        mag = np.where(over > 0, self.punch_nm + (self.tau_limit_nm - self.punch_nm) * frac, 0.0)
        out: np.ndarray = np.sign(e) * mag
        return out

    def measured_torque(self, commanded: np.ndarray, position: np.ndarray, load: np.ndarray) -> np.ndarray:
        """Load and position lag fused by inverse variance (the lag's: a tick through the slope)."""
        gain = (self.tau_limit_nm - self.punch_nm) / self.slope_rad if self.slope_rad > 0 else 0.0
        var_lag = (gain * RAD_PER_TICK) ** 2 / 6.0  # goal and present position each quantised to a tick
        var_load = self.settings.load_sd_nm ** 2
        if var_lag <= 0:
            return load
        lag = self.lag_torque(commanded, position)
        out: np.ndarray = (load / var_load + lag / var_lag) / (1.0 / var_load + 1.0 / var_lag)
        return out

    def _percept(self, t: float, valid: bool) -> Percept:
        contacts = self.tracker.contacts if valid else ()
        return Percept(t=t, contacts=contacts, posts_ahead=np.zeros((0, 2)), clearance=None, valid=valid,
                       source="proprioceptive")

    def _reset(self) -> None:
        self.tracker.reset()

    def update(self, t: float, commanded: np.ndarray, position: np.ndarray, load: np.ndarray) -> Percept:
        if not math.isfinite(t):
            raise ProprioError(f"proprio perception: time must be finite, got {t!r}")
        cmd = self._vector(commanded, "commanded")
        pos = self._vector(position, "position")
        tau_load = self._vector(load, "load")
        self._check_load(tau_load)
        prev, self._prev = self._prev, (t, cmd)
        self.last, self.last_evidence = None, None
        if prev is None or not 0.0 < t - prev[0] <= self.settings.stale_s:
            self._reset()
            self.last_kind = "reset"
            return self._percept(t, valid=prev is not None and t - prev[0] <= self.settings.stale_s)
        rate = (cmd - prev[1]) / (t - prev[0])
        if float(np.linalg.norm(rate)) < self.settings.min_rate_rad_s:
            self.last_kind = "keep"
            return self._percept(t, valid=True)  # a still shape: keep what was sensed
        self.last_kind = "evidence"
        ev = self.evidence(pos, rate, self.measured_torque(cmd, pos, tau_load))
        hyp = decide(ev, self.settings)
        self.last, self.last_evidence = hyp, ev
        self.tracker.update(t, hyp)
        return self._percept(t, valid=True)

    def _fit(self, pos: np.ndarray, rate: np.ndarray, tau: np.ndarray, sh: Shape, sets: list[tuple[int, ...]]
             ) -> Hypothesis | None:
        """The best of hypotheses with posts at the candidate points ``sets`` (each a tuple of indices into
        the points along the links), or None if none converges with every post believable."""
        s = self.settings
        lim = self.tau_limit_nm
        idx = np.array(sets)
        held = self.statics.held(pos, rate, self._links[idx], self._points[idx], shape=sh)
        chi = np.sum((tau[None, :] - np.clip(held.torque_nm, -lim, lim)) ** 2, axis=1) / self._var
        ok = held.converged & np.all(np.abs(held.force_n) >= s.min_force_n, axis=1)
        if not np.any(ok):
            return None
        j = int(np.argmin(np.where(ok, chi, np.inf)))
        return Hypothesis(tuple(int(x) for x in held.links[j]), tuple(int(x) for x in held.side[j]), 0.0,
                          float(chi[j]), tuple(float(x) for x in held.force_n[j]), sets[j])

    def evidence(self, pos: np.ndarray, rate: np.ndarray, tau: np.ndarray) -> Evidence:
        """Chi-squares of free ground and of the best hypotheses with 1 .. ``max_posts`` posts: every point
        for one post, then each best set grown by one of the ``pair_candidates`` best single points on
        another link (greedy)."""
        s = self.settings
        st = self.statics
        sh = st.shape(pos, rate)
        free = np.clip(st.free(pos, rate), -self.tau_limit_nm, self.tau_limit_nm)
        chi0 = float(np.sum((tau - free) ** 2) / self._var)
        if chi0 <= (s.chi2_free if s.chi2_floor is None else s.chi2_floor):
            return Evidence(chi0)
        lim = self.tau_limit_nm
        one = st.held(pos, rate, self._links[:, None], self._points[:, None], shape=sh)
        chi1 = np.sum((tau[None, :] - np.clip(one.torque_nm, -lim, lim)) ** 2, axis=1) / self._var
        ok1 = one.converged & (np.abs(one.force_n[:, 0]) >= s.min_force_n)
        if not np.any(ok1):
            return Evidence(chi0)
        chi1 = np.where(ok1, chi1, np.inf)
        i = int(np.argmin(chi1))
        best = [Hypothesis((int(self._links[i]),), (int(one.side[i, 0]),), chi0, float(chi1[i]),
                           (float(one.force_n[i, 0]),), (i,))]
        top = [j for j in np.argsort(chi1)[: s.pair_candidates].tolist() if np.isfinite(chi1[j])]
        while len(best) < s.max_posts and best[-1].chi2 > NOISE_CHI2:  # not yet explained to the noise
            sets: list[tuple[int, ...]]
            if len(best) == 1:  # pairs among the best single points
                sets = [(a, b) for n, a in enumerate(top) for b in top[n + 1:]
                        if self._links[a] != self._links[b]]
            else:  # the best set and one more point on a link it does not hold
                held = best[-1].points
                sets = [(*held, c) for c in top if self._links[c] not in {self._links[h] for h in held}]
            nxt = self._fit(pos, rate, tau, sh, sets) if sets else None
            if nxt is None:
                break
            best.append(replace(nxt, chi2_free=chi0))
        return Evidence(chi0, tuple(best))

