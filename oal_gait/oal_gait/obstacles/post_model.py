"""Obstacle contact in shape space: the one-post connections V1, V2 and the dense-post balance.

Model, the sign convention of V2 against the paper, and the dense-post case: docs/obstacle-model.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from oal_gait.mechanics.balance import BalanceError
from oal_gait.mechanics.connection import Model, body_velocity, connection, connection_grid, step_velocity
from oal_gait.mechanics.reconstruction import se2_compose, se2_exp
from oal_gait.mechanics.rft import CoulombFriction
from oal_gait.obstacles.lattice import Optimum, lattice_axis, optimize_fields

SIDES = ("left", "right")
DENSE_FRAME = "com-mean"


class ContactError(ValueError):
    """Bad contact-model input (the message says what and what is allowed)."""


def check_side(side: str) -> float:
    """+1 for a left post, -1 for a right post; anything else is an error."""
    if side == "left":
        return 1.0
    if side == "right":
        return -1.0
    raise ContactError(f"post side must be one of {', '.join(SIDES)}, got {side!r}")


def contact_frame(model: Model, i0: int) -> str:
    """Frame name of the contact link i0 (1 = head .. number of links), validated."""
    n = model.chain.n_links
    if isinstance(i0, bool) or not isinstance(i0, int | np.integer) or not 1 <= i0 <= n:
        raise ContactError(
            f"contact link i0 must be an integer in 1..{n} (1 = head, {n} = tail link), got {i0!r}"
        )
    return f"link:{int(i0)}"


@dataclass(frozen=True)
class PostFields:
    """V1, V2 and the contact force of one post on a (w1, w2) grid (indexing "ij")."""

    i0: int
    side: str
    w1: np.ndarray
    w2: np.ndarray
    v1: np.ndarray  # (n1, n2, 2) forward row of the constrained connection (m per rad)
    v1_theta: np.ndarray  # (n1, n2, 2) rotational row of the constrained connection
    v2: np.ndarray  # (n1, n2, 2) oriented lateral row: dw . v2 > 0 keeps the body on the post
    a_y: np.ndarray  # (n1, n2, 2) free lateral row A_y of link i0 (y to the left)
    contact_force: np.ndarray  # (n1, n2, 2) lateral force of the post per unit w_dot (e1, e2)
    body_length: float

    def other_side(self) -> PostFields:
        """The same grid with the post on the other side: V1 and the force are unchanged
        (the lateral constraint is the same), only the orientation of V2 flips."""
        return replace(self, side="right" if self.side == "left" else "left", v2=-self.v2)

    def mirrored(self) -> PostFields:
        """The other side's fields, by the mirror symmetry w -> -w (needs a symmetric grid)."""
        if not (np.allclose(self.w1, -self.w1[::-1]) and np.allclose(self.w2, -self.w2[::-1])):
            raise ContactError("mirroring needs a grid symmetric about the shape origin")
        flip = (slice(None, None, -1), slice(None, None, -1))
        return PostFields(
            i0=self.i0,
            side="right" if self.side == "left" else "left",
            w1=self.w1,
            w2=self.w2,
            v1=-self.v1[flip],
            v1_theta=self.v1_theta[flip],
            v2=-self.v2[flip],
            a_y=self.a_y[flip],
            contact_force=self.contact_force[flip],
            body_length=self.body_length,
        )


def single_post_fields(model: Model, i0: int, side: str, w1: np.ndarray, w2: np.ndarray) -> PostFields:
    """V1 (constrained forward row), oriented V2 and contact force on the grid w1 x w2."""
    sign = check_side(side)
    m = model.with_frame(contact_frame(model, i0))
    held = connection_grid(m, w1, w2, fixed=("y",))
    free = connection_grid(m, w1, w2)
    a_y = free.A[..., 1, :]
    return PostFields(
        i0=int(i0),
        side=side,
        w1=held.w1,
        w2=held.w2,
        v1=held.A[..., 0, :],
        v1_theta=held.A[..., 2, :],
        v2=sign * a_y,
        a_y=a_y,
        contact_force=held.reaction[..., 0, :],
        body_length=float(model.chain.body_length),
    )


#: Friction regularisations tried, in order, when the dry-friction balance does not converge.
EPS_FALLBACK = (3e-4, 1e-3)


def with_friction_eps(model: Model, eps: float) -> Model:
    """The same model with another Coulomb regularisation eps (viscous models are returned as is)."""
    if not isinstance(model.ground, CoulombFriction):
        return model
    return replace(model, ground=replace(model.ground, eps=float(eps)))


def post_fields_robust(
    model: Model, i0: int, side: str, w1: np.ndarray, w2: np.ndarray
) -> tuple[PostFields, float | None]:
    """:func:`single_post_fields`, retried with a larger friction regularisation if needed.

    Near the straight shape a dry-friction body held at one link can be at the edge of
    sticking, where the regularised Newton solve may fail at a few grid points. Then the
    whole grid is recomputed with eps from :data:`EPS_FALLBACK` (the eps used is returned,
    None for a viscous ground, so callers report it); the last failure is raised.
    """
    eps = model.ground.eps if isinstance(model.ground, CoulombFriction) else None
    try:
        return single_post_fields(model, i0, side, w1, w2), eps
    except BalanceError:
        if eps is None:
            raise
        for e in EPS_FALLBACK:
            if e <= eps:
                continue
            try:
                return single_post_fields(with_friction_eps(model, e), i0, side, w1, w2), e
            except BalanceError:
                continue
        raise


@dataclass(frozen=True)
class Consistency:
    """How often a compressive contact force coincides with a free motion into the post."""

    samples: int  # samples with a non-negligible free lateral velocity
    agree: int
    pressing: int  # samples where the free motion pushes into the post

    @property
    def fraction(self) -> float:
        return self.agree / self.samples if self.samples else float("nan")


def contact_consistency(
    model: Model, i0: int, side: str, theta_m: float, samples: int = 400, seed: int = 0
) -> Consistency:
    """Direct balance solves at random (w, w_dot): is the post force compressive iff pressing?

    w uniform in [-theta_m, theta_m]^2, w_dot uniform on the unit circle. For each sample the
    free lateral velocity xi_y (no post) and the constrained lateral force F_y (link i0 held)
    are solved directly (no linearisation). Pressing: sign * xi_y > 0; compressive:
    sign * F_y < 0 (the post pushes away from itself). Samples with |xi_y| below 1e-9 of the
    typical speed are dropped (no contact decision there).
    """
    sign = check_side(side)
    if not (math.isfinite(theta_m) and theta_m > 0):
        raise ContactError(f"theta_m must be finite and > 0, got {theta_m!r}")
    m = model.with_frame(contact_frame(model, i0))
    rng = np.random.default_rng(seed)
    w = rng.uniform(-theta_m, theta_m, size=(samples, 2))
    ang = rng.uniform(0.0, 2.0 * math.pi, size=samples)
    w_dot = np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    free = body_velocity(m, w, w_dot)
    held = body_velocity(m, w, w_dot, fixed=("y",))
    xi_y = free.xi[:, 1]
    f_y = held.reaction[:, 0]
    keep = np.abs(xi_y) > 1e-9 * model.chain.body_length
    pressing = sign * xi_y[keep] > 0
    compressive = sign * f_y[keep] < 0
    return Consistency(
        samples=int(keep.sum()), agree=int(np.sum(pressing == compressive)), pressing=int(pressing.sum())
    )


@dataclass(frozen=True)
class DenseFields:
    """Forward row of the central-body-axis constrained connection and its height function."""

    w1: np.ndarray
    w2: np.ndarray
    a_x: np.ndarray  # (n1, n2, 2)
    height: np.ndarray  # (n1, n2) curl dA_x2/dw1 - dA_x1/dw2
    body_length: float


def _dense_model(model: Model, frame: str | None) -> Model:
    """The model in the frame whose lateral and rotational velocity the dense posts hold
    (default :data:`DENSE_FRAME`; the model itself if it is already in that frame)."""
    f = DENSE_FRAME if frame is None else frame
    return model if model.frame == f else model.with_frame(f)


def dense_fields(model: Model, w1: np.ndarray, w2: np.ndarray, frame: str | None = None) -> DenseFields:
    """The densely-packed-posts model (Eq. 9) on a grid: forward row and its curl."""
    m = _dense_model(model, frame)
    g = connection_grid(m, w1, w2, fixed=("y", "theta"))
    a_x = g.A[..., 0, :]
    curl = np.gradient(a_x[..., 1], g.w1, axis=0) - np.gradient(a_x[..., 0], g.w2, axis=1)
    return DenseFields(w1=g.w1, w2=g.w2, a_x=a_x, height=curl, body_length=float(model.chain.body_length))


def dense_displacement(
    model: Model, path: np.ndarray, velocity: str = "direct", frame: str | None = None
) -> float:
    """Forward displacement (body lengths) of a closed sampled path among dense posts.

    With lateral and rotational velocity of the central axis held at zero, the body frame
    only translates along its x axis, so the displacement is the sum of the forward motion
    of every segment: ``velocity="direct"`` solves the balance for each segment's own shape
    step at its midpoint (exact up to the sampling); "connection" is the paper's loop
    integral of the forward row A_x, trapezoid rule over the samples. ``frame``: the body frame
    the posts hold (default :data:`DENSE_FRAME`).
    """
    p = np.asarray(path, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 3:
        raise ContactError(f"path must be (L >= 3, 2) shape samples, got shape {p.shape}")
    m = _dense_model(model, frame)
    dw = np.diff(p, axis=0)
    if velocity == "direct":
        moved = float(np.sum(step_velocity(m, 0.5 * (p[1:] + p[:-1]), dw, fixed=("y", "theta")).xi[:, 0]))
    elif velocity == "connection":
        a_x = connection(m, p, fixed=("y", "theta")).A[..., 0, :]
        moved = float(np.sum(0.5 * (a_x[1:] + a_x[:-1]) * dw))
    else:
        raise ContactError(f"velocity must be 'direct' or 'connection', got {velocity!r}")
    return moved / float(model.chain.body_length)


def box_theta_m(basis: np.ndarray, limits: np.ndarray) -> float:
    """Largest theta_m for which every shape of [-theta_m, theta_m]^2 respects the joint limits.

    Joint k's angle is beta1_k w1 + beta2_k w2; over the box its largest magnitude is
    theta_m (|beta1_k| + |beta2_k|), so theta_m = min_k limit_k / (|beta1_k| + |beta2_k|).
    """
    b = np.asarray(basis, dtype=float)
    lim = np.broadcast_to(np.asarray(limits, dtype=float), b.shape[:1])
    reach = np.abs(b).sum(axis=1)
    ok = reach > 0
    if not ok.any():
        raise ContactError("the shape basis moves no joint")
    return float(np.min(lim[ok] / reach[ok]))


def max_joint_angle(basis: np.ndarray, w: np.ndarray) -> float:
    """Largest |joint angle| over shapes w (..., 2)."""
    return float(np.max(np.abs(np.asarray(w, dtype=float) @ np.asarray(basis, dtype=float).T)))


@dataclass(frozen=True)
class PostOptimum:
    """The lattice optimum of one post: fields, DAG, path and diagnostics."""

    fields: PostFields
    optimum: Optimum
    theta_m: float
    n: int
    algorithm: str
    weight_rule: str

    @property
    def displacement_bl(self) -> float:
        return self.optimum.path.value / self.fields.body_length


def optimize_post(
    model: Model,
    i0: int,
    side: str,
    n: int,
    theta_m: float,
    algorithm: str = "fast",
    weight_rule: str = "trapezoid",
    fields: PostFields | None = None,
) -> PostOptimum:
    """Fields of one post on the (n+1)^2 lattice over [-theta_m, theta_m]^2, then the best path."""
    check_side(side)
    contact_frame(model, i0)
    w = lattice_axis(n, theta_m)
    if fields is None:
        fields = single_post_fields(model, i0, side, w, w)
    elif not (
        fields.i0 == i0
        and fields.side == side
        and np.array_equal(fields.w1, w)
        and np.array_equal(fields.w2, w)
    ):
        raise ContactError("precomputed fields do not match i0, side and the lattice")
    opt = optimize_fields(w, w, fields.v1, fields.v2, algorithm=algorithm, weight_rule=weight_rule)
    return PostOptimum(
        fields=fields,
        optimum=opt,
        theta_m=float(theta_m),
        n=int(n),
        algorithm=algorithm,
        weight_rule=weight_rule,
    )


def path_pose_change(
    model: Model, i0: int, path: np.ndarray, substeps: int = 4, velocity: str = "direct"
) -> np.ndarray:
    """Exact pose change (x, y, alpha) of the link-i0 frame along a shape path on the post.

    The lattice objective is the line integral of V1 (first order, like the paper). This
    integrates the held balance (link i0 laterally fixed) on SE(2) instead: each segment is
    cut into ``substeps`` pieces, the body displacement of a piece (``velocity="direct"``: the
    balance solved for that step, :func:`connection.step_velocity`; "connection": the paper's
    A(w_mid) dw) is applied through the exact SE(2) exponential, pieces composed in order.
    x and y are in the frame's initial axes (metres); x is the forward displacement, y comes
    only from turning (the frame itself never moves sideways).
    """

    p = np.asarray(path, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 2:
        raise ContactError(f"path must be (L >= 2, 2) shape samples, got shape {p.shape}")
    if not isinstance(substeps, int) or substeps < 1:
        raise ContactError(f"substeps must be an integer >= 1, got {substeps!r}")
    m = model.with_frame(contact_frame(model, i0))
    s = (np.arange(substeps) + 0.5) / substeps
    a, b = p[:-1], p[1:]
    mids = (a[:, None, :] + s[None, :, None] * (b - a)[:, None, :]).reshape(-1, 2)
    dw = np.repeat((b - a) / substeps, substeps, axis=0)
    if velocity == "direct":
        xi = step_velocity(m, mids, dw, fixed=("y",)).xi
    elif velocity == "connection":
        xi = np.einsum("kij,kj->ki", connection(m, mids, fixed=("y",)).A, dw)
    else:
        raise ContactError(f"velocity must be 'direct' or 'connection', got {velocity!r}")
    g = np.zeros(3)
    for step in se2_exp(xi):
        g = se2_compose(g, step)
    return g
