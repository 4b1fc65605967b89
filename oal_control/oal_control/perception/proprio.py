"""Proprioceptive perception: which link touches a post, and on which side, from the yaw servos alone.

Per joint_states update: the joint torques are estimated from the present load (the AX-12A's inferred
drive output, N m) and from the position lag behind the goal through the servo's compliance law, fused by
their variances. The quasi-static model (perception.statics) predicts the torques the same shape change
needs on free ground, and the torque change per newton of a post force at points along each link and at
the head tip (the force's moment plus the ground's re-balancing: its signature); a contact is sensed when
the free-ground prediction misses the measured torques by more than their noise (chi-square on the
joints) and one post's signature explains the miss, clearly better than any post on another link or side;
the sign of its fitted force gives the side. A (link, side) is reported once it holds for ``confirm`` of
``window`` updates. Model, figures, limits: docs/perception.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from oal_control.perception.statics import GroundStatics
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
    dead_band_nm: float = 0.0235  # present load: 16 units of 1.5/1023 N m read 0 (servo_load.yaml)
    saturated: float = 0.97  # a joint at this fraction of the torque limit is saturated
    model_sd_nm: float = 0.01  # quasi-static free-ground prediction error (measured: docs/perception.md)
    chi2_free: float = 30.0  # sum over joints of (residual / sd)^2 beyond which free ground is rejected
    chi2_floor: float | None = None  # hypotheses computed above this (default chi2_free; lower for replays)
    explained: float = 0.15  # a hypothesis must leave at most this fraction of the free residual
    fit_chi2: float = 200.0  # ... and fit the torques to this chi-square (a worse fit: posts unexplained)
    distinct: float = 3.0  # the best single post must beat any on another link or side by this chi-square
    min_force_n: float = 0.3  # the smallest post force believed (N)
    confirm: int = 3  # updates of the last ``window`` a contact must be in before it is reported
    window: int = 4
    gain: float | None = None  # or once the chi-square gained over free ground sums to this in the window
    second_post: float = 0.5  # a second post must cut the best single-post chi-square by this factor
    pair_candidates: int = 6  # more posts are sought among this many best single-post points
    max_posts: int = 1  # the most posts a hypothesis holds (more: more detections, more false alarms)
    stale_s: float = 0.25  # joint states older than this: valid=False
    min_rate_rad_s: float = 0.05  # commanded shape speed below which torques carry no contact information
    points_per_link: int = 5  # contact points tried along each link

    def __post_init__(self) -> None:
        for name in ("load_sd_nm", "dead_band_nm", "saturated", "model_sd_nm", "chi2_free", "chi2_floor",
                     "explained", "fit_chi2", "distinct", "min_force_n", "stale_s", "min_rate_rad_s",
                     "second_post", "gain"):
            v = getattr(self, name)
            if v is None and name in ("chi2_floor", "gain"):
                continue
            unbounded = name == "fit_chi2" and v == math.inf  # no bound on the fit
            if isinstance(v, bool) or not isinstance(v, int | float) or not (math.isfinite(v) or unbounded) \
                    or v < 0:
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
    magnitude_n: tuple[float, ...] = ()  # each post's whole force (N; at the head tip with its axial part)

    def weakest_n(self) -> float:
        """The smallest post force of the hypothesis (N)."""
        return min(self.magnitude_n or tuple(abs(f) for f in self.force_n))


@dataclass(frozen=True)
class Evidence:
    """What one update's torques say: free ground's chi-square, the best hypotheses with 1, 2, ... posts."""

    chi2_free: float
    best: tuple[Hypothesis, ...] = ()
    runner_up: float = math.inf  # chi-square of the best single post on another link or side than best[0]


NO_CONTACT: tuple[int, ...] = ()
#: Twice the chi-square expected of noise alone on the six joints: a fit this good needs no more posts.
NOISE_CHI2 = 12.0
#: A saturated joint's torque is only known to exceed the limit: its variance is this many times larger.
SATURATED_VAR_FACTOR = 100.0


def decide(ev: Evidence, s: ProprioSettings) -> Hypothesis:
    """The contacts an update's evidence supports: none unless free ground is rejected (chi2_free) and a
    hypothesis explains the residual (its chi-square at most ``explained`` of free ground's); one more post
    only if it cuts the chi-square by ``second_post``; posts weaker than ``min_force_n`` are not believed."""
    none = Hypothesis(NO_CONTACT, NO_CONTACT, ev.chi2_free, ev.chi2_free, ())
    if ev.chi2_free <= s.chi2_free or not ev.best:
        return none
    best = ev.best[0]
    if ev.runner_up - best.chi2 < s.distinct:  # another link or side explains it about as well
        return none
    for more in ev.best[1: s.max_posts]:
        if more.chi2 >= s.second_post * best.chi2:
            break
        best = more
    if best.chi2 > min(s.explained * ev.chi2_free, s.fit_chi2) or best.weakest_n() < s.min_force_n:
        return none
    return best


class ContactTracker:
    """Reports a (link, side) once it is in ``confirm`` of the last ``window`` decided hypotheses, or once
    the chi-square those hypotheses gained over free ground adds up to ``gain`` within the window (a
    windowed likelihood-ratio test: one firm update or several weak ones), and keeps it while it is in any
    of them (hysteresis against a hypothesis flickering between updates)."""

    def __init__(self, confirm: int, window: int, gain: float | None = None) -> None:
        self.confirm, self.window, self.gain = confirm, window, gain
        self._history: list[tuple[set[tuple[int, int]], float]] = []
        self.reported: dict[tuple[int, int], SensedContact] = {}

    def reset(self) -> None:
        self._history, self.reported = [], {}

    def update(self, t: float, hyp: Hypothesis) -> tuple[SensedContact, ...]:
        keys = set(zip(hyp.links, hyp.sides, strict=True))
        self._history.append((keys, hyp.chi2_free - hyp.chi2 if keys else 0.0))
        del self._history[: -self.window]
        counts: dict[tuple[int, int], int] = {}
        gains: dict[tuple[int, int], float] = {}
        for ks, g in self._history:
            for k in ks:
                counts[k] = counts.get(k, 0) + 1
                gains[k] = gains.get(k, 0.0) + g
        kept = {k: c for k, c in self.reported.items() if counts.get(k, 0) > 0}
        for k, n in counts.items():
            firm = self.gain is not None and gains[k] >= self.gain
            if (n >= self.confirm or firm) and k not in kept:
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
        # candidate points: k along each link's side (a force along its normal), then the head tip, where a
        # post ahead pushes along the axis as well (one more signature column, the tip's axial force)
        self._links = np.concatenate([np.repeat(np.arange(ll.size), k), [0, 0]])
        self._points = np.concatenate([(ll[:, None] * frac[None, :]).reshape(-1), [0.5 * ll[0]] * 2])
        self._axial = np.zeros(self._links.size, dtype=bool)
        self._axial[-1] = True
        self._tip = self._links.size - 2  # the tip's point; its axial column is self._tip + 1
        self._prev: tuple[float, np.ndarray] | None = None
        self.tracker = ContactTracker(self.settings.confirm, self.settings.window, self.settings.gain)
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

    def _lag_var(self) -> float:
        """Variance of the lag torque: goal and present position each quantised to a tick, times the slope."""
        gain = (self.tau_limit_nm - self.punch_nm) / self.slope_rad if self.slope_rad > 0 else 0.0
        return float((gain * RAD_PER_TICK) ** 2 / 6.0)

    def measured_torque(self, commanded: np.ndarray, position: np.ndarray, load: np.ndarray) -> np.ndarray:
        """Load and position lag fused by inverse variance (the lag's: a tick through the slope; a reading
        of 0 is a dead-band reading, uniform within the band)."""
        var_lag = self._lag_var()
        s = self.settings
        var_load = np.where(load == 0.0, s.dead_band_nm ** 2 / 3.0, s.load_sd_nm ** 2)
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

    def evidence(self, pos: np.ndarray, rate: np.ndarray, tau: np.ndarray) -> Evidence:
        """Chi-squares of free ground and of the best hypotheses with 1 .. ``max_posts`` posts. The post
        force enters linearly through each candidate point's signature (statics.free_and_signatures: the
        torques per newton along the link's left normal; at the head tip also along the axis), so a
        hypothesis is a weighted least-squares fit of the free-ground residual: every point alone, then
        each best set grown by one of the ``pair_candidates`` best single points on another link (all pairs
        first). Saturated joints (the torque limit) and dead-band readings weigh less: their torque is
        known only to a bound."""
        s = self.settings
        free, sig = self.statics.free_and_signatures(pos, rate, self._links, self._points, self._axial)
        lim = self.tau_limit_nm
        resid = tau - np.clip(free, -lim, lim)
        w = 1.0 / self._joint_var(tau)
        chi0 = float(np.sum(w * resid ** 2))
        if chi0 <= (s.chi2_free if s.chi2_floor is None else s.chi2_floor):
            return Evidence(chi0)
        n_side = self._tip
        g = sig[:n_side]
        gw = g * w[None, :]
        gg = np.sum(gw * g, axis=1)  # (P,) g' W g
        ge = gw @ resid  # (P,) g' W e
        ok = gg > 1e-12
        force = np.where(ok, ge / np.where(ok, gg, 1.0), 0.0)
        chi1 = np.where(ok & (np.abs(force) >= s.min_force_n), chi0 - force * ge, np.inf)
        singles = [self._hypothesis(chi0, float(chi1[i]), (i,), (float(force[i]),)) for i in range(n_side)]
        tip = self._fit_sets([(self._tip,)], sig, w, resid, chi0)
        chis = np.append(chi1, np.inf if tip is None else tip.chi2)
        if tip is not None:
            singles.append(tip)
        i = int(np.argmin(chis))
        if not np.isfinite(chis[i]):
            return Evidence(chi0)
        best = [singles[i]]
        # the runner-up: the best single post on another link, or on the other side of the same link (the
        # head tip's fit, whose side rests on a small lateral part, does not contest a side of the head link)
        rival = [h.chi2 for n, h in enumerate(singles) if h.links != best[0].links
                 or (h.sides != best[0].sides and self._tip not in (n, i))]
        runner_up = min(rival, default=math.inf)
        top = [int(j) for j in np.argsort(chis)[: s.pair_candidates] if np.isfinite(chis[j])]
        while len(best) < s.max_posts and best[-1].chi2 > NOISE_CHI2:  # not yet explained to the noise
            held = best[-1].points
            sets = [(*held, c) for c in top if int(self._links[c]) not in {int(self._links[h]) for h in held}]
            if len(best) == 1:  # every pair among the best single points, not only those with the best
                sets = [(a, b) for n, a in enumerate(top) for b in top[n + 1:]
                        if self._links[a] != self._links[b]]
            fit = self._fit_sets(sets, sig, w, resid, chi0)
            if fit is None:
                break
            best.append(fit)
        return Evidence(chi0, tuple(best), runner_up)

    def _joint_var(self, tau: np.ndarray) -> np.ndarray:
        """Per joint variance of the measured torque against the model: the fused reading's, the model's,
        and a saturated joint's (known only to exceed). A dead-band reading's variance (band^2 / 3) is the
        noise's to 1 % with config/servo_load.yaml's figures, so the fused variance does not depend on it."""
        s = self.settings
        var_load = s.load_sd_nm ** 2
        var_lag = self._lag_var()
        var = var_load if var_lag <= 0 else 1.0 / (1.0 / var_load + 1.0 / var_lag)
        saturated = np.abs(tau) >= s.saturated * self.tau_limit_nm
        out: np.ndarray = (var + s.model_sd_nm ** 2) * np.where(saturated, SATURATED_VAR_FACTOR, 1.0)
        return out

    def _hypothesis(self, chi0: float, chi2: float, points: tuple[int, ...], force: tuple[float, ...],
                    magnitude: tuple[float, ...] = ()) -> Hypothesis:
        links = tuple(int(self._links[p]) for p in points)
        sides = tuple(1 if f < 0.0 else -1 for f in force)  # a force to the right: the post on the left
        return Hypothesis(links, sides, chi0, chi2, force, points, magnitude or tuple(abs(f) for f in force))

    def _fit_sets(self, sets: list[tuple[int, ...]], sig: np.ndarray, w: np.ndarray, resid: np.ndarray,
                  chi0: float) -> Hypothesis | None:
        """The best weighted least-squares fit of the residual by the signatures of each set of points (the
        head tip with its axial column), or None when no set has every post at least ``min_force_n`` and
        every tip force pushing the head back."""
        if not sets:
            return None
        tip = self._tip
        cols = [(*pts, tip + 1) if tip in pts else pts for pts in sets]
        best: Hypothesis | None = None
        for m in sorted({len(c) for c in cols}):  # one batched solve per number of columns
            group = [(pts, c) for pts, c in zip(sets, cols, strict=True) if len(c) == m]
            idx = np.array([c for _, c in group])  # (B, m)
            g = sig[idx]  # (B, m, J)
            a = np.einsum("bmj,j,bkj->bmk", g, w, g) + 1e-12 * np.eye(m)[None]
            rhs = np.einsum("bmj,j,j->bm", g, w, resid)
            force = np.linalg.solve(a, rhs[..., None])[..., 0]
            chi = chi0 - np.sum(force * rhs, axis=1)
            for b, (pts, c) in enumerate(group):
                f = dict(zip(c, force[b].tolist(), strict=True))
                if tip in pts and f[tip + 1] > 0.0:  # a post ahead pushes the head back, never forward
                    continue
                mags = [math.hypot(f[p], f[tip + 1]) if p == tip else abs(f[p]) for p in pts]
                if min(mags) < self.settings.min_force_n or (best is not None and chi[b] >= best.chi2):
                    continue
                best = self._hypothesis(chi0, float(chi[b]), pts, tuple(f[p] for p in pts), tuple(mags))
        return best
