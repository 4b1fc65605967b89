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
    model_sd_nm: float = 0.02  # quasi-static free-ground prediction error (measured: docs/perception.md)
    chi2_free: float = 40.0  # sum over joints of (residual / sd)^2 beyond which free ground is rejected
    explained: float = 0.35  # a hypothesis must leave at most this fraction of the free residual
    min_force_n: float = 0.05  # the smallest post force believed (N)
    confirm: int = 2  # consecutive updates a hypothesis must hold before it is reported
    stale_s: float = 0.25  # joint states older than this: valid=False
    min_rate_rad_s: float = 0.05  # commanded shape speed below which torques carry no contact information
    points_per_link: int = 3  # contact points tried along each link

    def __post_init__(self) -> None:
        for name in ("load_sd_nm", "model_sd_nm", "chi2_free", "explained", "min_force_n", "stale_s",
                     "min_rate_rad_s"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
                raise ProprioError(f"proprio settings: {name} must be a finite number >= 0, got {v!r}")
        for name in ("confirm", "points_per_link"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ProprioError(f"proprio settings: {name} must be an integer >= 1, got {v!r}")


@dataclass(frozen=True)
class Hypothesis:
    """The best explanation of one update's torques (for diagnostics and the detection benchmark)."""

    link: int | None  # None: free ground
    side: int
    chi2_free: float
    chi2: float
    force_n: float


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
        ll = self.statics.chain.link_lengths
        k = self.settings.points_per_link
        frac = 0.5 - (np.arange(k) + 0.5) / k  # contact points evenly along each link
        self._links = np.repeat(np.arange(ll.size), k)
        self._points = (ll[:, None] * frac[None, :]).reshape(-1)
        self._xi0: np.ndarray | None = None
        self._prev: tuple[float, np.ndarray] | None = None
        self._candidate: tuple[int, int] | None = None
        self._count = 0
        self._reported: SensedContact | None = None
        self.last: Hypothesis | None = None

    def set_compliance(self, torque_limit_nm: float, margin_rad: float, slope_rad: float) -> None:
        """The servos' current output limit and compliance (a compliance preset changes them)."""
        values = (("torque_limit_nm", torque_limit_nm), ("margin_rad", margin_rad), ("slope_rad", slope_rad))
        for name, v in values:
            if not (math.isfinite(v) and v >= 0):
                raise ProprioError(f"proprio compliance: {name} must be finite and >= 0, got {v!r}")
        self.tau_limit_nm, self.margin_rad, self.slope_rad = torque_limit_nm, margin_rad, slope_rad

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
        """The servo torque its position lag implies: dead zone of the margin, rise over the slope (N m)."""
        e = commanded - position
        over = np.maximum(np.abs(e) - self.margin_rad, 0.0)
        frac = np.minimum(over / self.slope_rad, 1.0) if self.slope_rad > 0 else (over > 0).astype(float)
        out: np.ndarray = np.sign(e) * self.tau_limit_nm * frac
        return out

    def measured_torque(self, commanded: np.ndarray, position: np.ndarray, load: np.ndarray) -> np.ndarray:
        """Load and position lag fused by inverse variance (the lag's: a tick through the slope)."""
        gain = self.tau_limit_nm / self.slope_rad if self.slope_rad > 0 else 0.0
        var_lag = (gain * RAD_PER_TICK) ** 2 / 6.0  # goal and present position each quantised to a tick
        var_load = self.settings.load_sd_nm ** 2
        if var_lag <= 0:
            return load
        lag = self.lag_torque(commanded, position)
        out: np.ndarray = (load / var_load + lag / var_lag) / (1.0 / var_load + 1.0 / var_lag)
        return out

    def _percept(self, t: float, valid: bool) -> Percept:
        contacts = (self._reported,) if self._reported is not None and valid else ()
        return Percept(t=t, contacts=contacts, posts_ahead=np.zeros((0, 2)), clearance=None, valid=valid,
                       source="proprioceptive")

    def _reset(self) -> None:
        self._candidate, self._count, self._reported = None, 0, None

    def update(self, t: float, commanded: np.ndarray, position: np.ndarray, load: np.ndarray) -> Percept:
        if not math.isfinite(t):
            raise ProprioError(f"proprio perception: time must be finite, got {t!r}")
        cmd = self._vector(commanded, "commanded")
        pos = self._vector(position, "position")
        tau_load = self._vector(load, "load")
        self._check_load(tau_load)
        prev, self._prev = self._prev, (t, cmd)
        if prev is None or not 0.0 < t - prev[0] <= self.settings.stale_s:
            self._reset()
            self.last = None
            return self._percept(t, valid=prev is not None and t - prev[0] <= self.settings.stale_s)
        rate = (cmd - prev[1]) / (t - prev[0])
        if float(np.linalg.norm(rate)) < self.settings.min_rate_rad_s:
            self.last = None
            return self._percept(t, valid=True)  # a still shape: keep what was sensed
        hyp = self._explain(pos, rate, self.measured_torque(cmd, pos, tau_load))
        self.last = hyp
        self._track(t, hyp)
        return self._percept(t, valid=True)

    def _explain(self, pos: np.ndarray, rate: np.ndarray, tau: np.ndarray) -> Hypothesis:
        s = self.settings
        lim = self.tau_limit_nm
        var = s.load_sd_nm ** 2 + s.model_sd_nm ** 2
        free = np.clip(self.statics.free(pos, rate)[0], -lim, lim)
        chi0 = float(np.sum((tau - free) ** 2) / var)
        if chi0 <= s.chi2_free:
            return Hypothesis(None, 0, chi0, chi0, 0.0)
        best = Hypothesis(None, 0, chi0, chi0, 0.0)
        xi0 = self._xi0 if self._xi0 is not None and self._xi0.shape == (self._links.size, 3) else None
        held = self.statics.held(pos, rate, self._links, self._points, xi0)
        self._xi0 = np.where(held.converged[:, None], held.xi, 0.0) if np.all(held.converged) else None
        pred = np.clip(held.torque_nm, -lim, lim)
        chi = np.sum((tau[None, :] - pred) ** 2, axis=1) / var
        ok = held.converged & (np.abs(held.force_n) >= s.min_force_n)
        if np.any(ok):
            i = int(np.argmin(np.where(ok, chi, np.inf)))
            best = Hypothesis(int(held.link[i]), int(held.side[i]), chi0, float(chi[i]),
                              float(held.force_n[i]))
        if best.link is None or best.chi2 > s.explained * chi0:
            return Hypothesis(None, 0, chi0, best.chi2, best.force_n)
        return best

    def _track(self, t: float, hyp: Hypothesis) -> None:
        key = (hyp.link, hyp.side) if hyp.link is not None else None
        if key is None:
            self._reset()
            return
        if key == self._candidate:
            self._count += 1
        else:
            self._candidate, self._count = key, 1
        if self._count >= self.settings.confirm:
            rep = self._reported
            if rep is None or (rep.link, rep.side) != key:
                self._reported = SensedContact(link=key[0], side=key[1], post=None, t=t)
