"""Planar N-link chain: geometry, body frames and kinematics (batched over shapes).

Conventions (link numbering, joint signs, body frames, elements): docs/conventions.md.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

from oal_description.robot import load_robot

if TYPE_CHECKING:
    from oal_description.robot import Robot


class ChainError(ValueError):
    """Bad chain geometry, frame name or joint-angle array (message says what is allowed)."""


@dataclass(frozen=True, eq=False)
class Chain:
    """A planar serial chain of rigid links, head to tail."""

    link_lengths: np.ndarray
    elements_per_link: int = 10

    def __post_init__(self) -> None:
        lengths = np.array(self.link_lengths, dtype=float).reshape(-1)
        if lengths.size < 2:
            raise ChainError(f"a chain needs at least 2 links, got {lengths.size}")
        if not np.all(np.isfinite(lengths)) or np.any(lengths <= 0):
            raise ChainError(f"link lengths must be finite and > 0, got {lengths.tolist()}")
        m = self.elements_per_link
        if not isinstance(m, int | np.integer) or isinstance(m, bool) or m < 1:
            raise ChainError(f"elements_per_link must be an integer >= 1, got {m!r}")
        lengths.setflags(write=False)
        object.__setattr__(self, "link_lengths", lengths)
        object.__setattr__(self, "elements_per_link", int(m))

    @classmethod
    def from_robot(cls, robot: Robot | None = None, elements_per_link: int = 10) -> Chain:
        """The planar chain of a robot description (default: config/robot.yaml)."""
        if robot is None:

            robot = load_robot()
        return cls(robot.planar_link_lengths(), elements_per_link)

    @classmethod
    def equal(cls, n_links: int, total_length: float = 1.0, elements_per_link: int = 10) -> Chain:
        """n_links equal links of the given total length."""
        if not isinstance(n_links, int | np.integer) or isinstance(n_links, bool) or n_links < 2:
            raise ChainError(f"a chain needs an integer number of links >= 2, got {n_links!r}")
        if not (math.isfinite(total_length) and total_length > 0):
            raise ChainError(f"total_length must be finite and > 0, got {total_length!r}")
        return cls(np.full(int(n_links), total_length / n_links), elements_per_link)

    @property
    def n_links(self) -> int:
        return int(self.link_lengths.size)

    @property
    def n_joints(self) -> int:
        return self.n_links - 1

    @property
    def body_length(self) -> float:
        return float(self.link_lengths.sum())

    @property
    def n_elements(self) -> int:
        return self.n_links * self.elements_per_link

    @property
    def element_lengths(self) -> np.ndarray:
        """(E,) element lengths, head to tail."""
        return np.repeat(self.link_lengths / self.elements_per_link, self.elements_per_link)

    @property
    def element_offsets(self) -> np.ndarray:
        """(E,) signed distance of each element midpoint from its link midpoint (toward head > 0)."""
        m = self.elements_per_link
        frac = 0.5 - (np.arange(m) + 0.5) / m  # first element is the head-most one
        return (self.link_lengths[:, None] * frac[None, :]).reshape(-1)

    def __repr__(self) -> str:
        return f"Chain(link_lengths={self.link_lengths.tolist()}, elements_per_link={self.elements_per_link})"


# ----------------------------------------------------------------------------- frames

FRAME_HELP = "head | tail | centre | com-mean | link:K (K = 1..L, head = 1)"


class FrameOffset(Protocol):
    """A shape-dependent offset h(r) of a body frame from its base frame (e.g. minimum perturbation
    coordinates): origin moved by (x, y) in the base frame's axes, then turned by angle."""

    def __call__(self, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(h (..., 3) = (x, y, angle), dh/dr (..., 3, J)) at joint angles r (..., J)."""
        ...


@dataclass(frozen=True)
class FrameSpec:
    """A parsed body frame: ``link`` (1-based) or None for the com-mean frame, optionally moved
    by a shape-dependent ``offset`` from that base frame."""

    name: str
    link: int | None
    offset: FrameOffset | None = None


def parse_frame(frame: str | FrameSpec, n_links: int) -> FrameSpec:
    """Canonical frame of a name (see docs/conventions.md); clear error for an unknown one."""
    if isinstance(frame, FrameSpec):
        if frame.link is not None and not 1 <= frame.link <= n_links:
            raise ChainError(f"frame {frame.name!r}: link {frame.link} outside 1..{n_links}")
        return frame
    if not isinstance(frame, str):
        raise ChainError(f"frame must be a string ({FRAME_HELP}), got {frame!r}")
    name = frame.strip().lower()
    if name == "head":
        return FrameSpec("head", 1)
    if name == "tail":
        return FrameSpec("tail", n_links)
    if name in ("centre", "center"):
        return FrameSpec("centre", (n_links + 1) // 2)
    if name == "com-mean":
        return FrameSpec("com-mean", None)
    m = re.fullmatch(r"link:(\d+)", name)
    if m:
        k = int(m.group(1))
        if not 1 <= k <= n_links:
            raise ChainError(f"frame {frame!r}: link index must be in 1..{n_links} (head = 1)")
        return FrameSpec(f"link:{k}", k)
    raise ChainError(f"unknown frame {frame!r}; allowed: {FRAME_HELP}")


# ----------------------------------------------------------------------------- kinematics

_J = np.array([[0.0, -1.0], [1.0, 0.0]])  # rotation by +90 degrees


def start_frame_displacement(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pose b (x, y, heading) seen from pose a: forward and lateral (m, along and across a's heading),
    rotation (rad); the per-cycle displacement metric of the simulator, the benchmark and the trial bags."""
    c, s = math.cos(a[2]), math.sin(a[2])
    d = b[:2] - a[:2]
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], b[2] - a[2]])


def _perp(v: np.ndarray) -> np.ndarray:
    """J v: v rotated by +90 degrees (last axis = 2)."""
    out = np.empty(v.shape)
    out[..., 0] = -v[..., 1]
    out[..., 1] = v[..., 0]
    return out


def _rotate(v: np.ndarray, angle: np.ndarray, cs: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """R(angle) v for v (..., n, 2) and angle (...,) broadcast over n; ``cs``: (cos, sin) of angle when
    already computed (:func:`_cos_sin`)."""
    c, s = _cos_sin(angle) if cs is None else cs
    x, y = v[..., 0], v[..., 1]
    out = np.empty(np.broadcast_shapes(v.shape, c.shape + (2,)))
    out[..., 0] = c * x - s * y
    out[..., 1] = s * x + c * y
    return out


def _cos_sin(angle: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(cos, sin) of angle (...,) as (..., 1), to broadcast over the points of :func:`_rotate`."""
    return np.cos(angle)[..., None], np.sin(angle)[..., None]


def check_joint_angles(chain: Chain, r: np.ndarray, name: str = "joint angles") -> np.ndarray:
    r = np.asarray(r, dtype=float)
    if r.ndim == 0 or r.shape[-1] != chain.n_joints:
        raise ChainError(f"{name}: last axis must have {chain.n_joints} entries (one per joint), got shape "
                         f"{r.shape}")
    if not np.all(np.isfinite(r)):
        raise ChainError(f"{name} contain NaN or infinite values")
    return r


@dataclass(frozen=True)
class _HeadKinematics:
    """Link geometry in the head frame (head link midpoint at origin, along +x)."""

    theta: np.ndarray  # (..., L) link angles
    mid: np.ndarray  # (..., L, 2) link midpoints
    joints: np.ndarray  # (..., L-1, 2) joint positions (joint k between link k and k+1)


def _head_kinematics(chain: Chain, r: np.ndarray) -> _HeadKinematics:
    lengths = chain.link_lengths
    theta = np.zeros(r.shape[:-1] + (lengths.shape[0],))
    np.cumsum(r, axis=-1, out=theta[..., 1:])
    step = np.empty(theta.shape + (2,))  # (..., L, 2): head end minus tail end of each link
    np.multiply(lengths, np.cos(theta), out=step[..., 0])
    np.multiply(lengths, np.sin(theta), out=step[..., 1])
    front = np.empty(step.shape)  # head end of each link
    front[..., 0, 0], front[..., 0, 1] = lengths[0] / 2.0, 0.0
    np.cumsum(step[..., :-1, :], axis=-2, out=front[..., 1:, :])
    front[..., 1:, :] = front[..., :1, :] - front[..., 1:, :]
    mid = front - 0.5 * step
    joints = front[..., 1:, :]
    return _HeadKinematics(theta, mid, joints)


def _link_rates(chain: Chain, kin: _HeadKinematics, rdot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(theta_dot (..., L), S (..., L, 2)) with the head frame held still.

    A point q fixed on link k moves with q_dot = J (theta_dot_k q - S_k): joint j turns every
    link behind it about the joint position P_j, so q_dot = sum_{j<k} rdot_j J (q - P_j).
    """
    zeros = np.zeros(rdot.shape[:-1] + (1,))
    theta_dot = np.concatenate([zeros, np.cumsum(rdot, axis=-1)], axis=-1)
    terms = rdot[..., :, None] * kin.joints  # (..., L-1, 2)
    zeros2 = np.zeros(terms.shape[:-2] + (1, 2))
    s = np.concatenate([zeros2, np.cumsum(terms, axis=-2)], axis=-2)
    return theta_dot, s


def _base_in_head(chain: Chain, kin: _HeadKinematics, spec: FrameSpec) -> tuple[np.ndarray, np.ndarray]:
    """Pose (origin (..., 2), angle (...)) of a frame's base (link or com-mean) in head-frame coordinates."""
    if spec.link is not None:
        k = spec.link - 1
        return kin.mid[..., k, :], kin.theta[..., k]
    w = chain.link_lengths / chain.body_length
    return np.einsum("...ki,k->...i", kin.mid, w), kin.theta @ w


def _offset_of(spec: FrameSpec, kin: _HeadKinematics) -> tuple[np.ndarray, np.ndarray] | None:
    """The frame's offset h and dh/dr at the joint angles of ``kin`` (None without an offset)."""
    if spec.offset is None:
        return None
    h, dh = spec.offset(np.diff(kin.theta, axis=-1))  # r_j = theta_{j+1} - theta_j
    return np.asarray(h, dtype=float), np.asarray(dh, dtype=float)


def _frame_in_head(
    chain: Chain, kin: _HeadKinematics, spec: FrameSpec, off: tuple[np.ndarray, np.ndarray] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Pose (origin (..., 2), angle (...)) of a body frame in head-frame coordinates."""
    origin, angle = _base_in_head(chain, kin, spec)
    off = _offset_of(spec, kin) if off is None else off
    if off is None:
        return origin, angle
    h = off[0]
    return origin + _rotate(h[..., None, :2], angle)[..., 0, :], angle + h[..., 2]


def _frame_rates_in_head(
    chain: Chain, kin: _HeadKinematics, spec: FrameSpec, theta_dot: np.ndarray, s: np.ndarray,
    off: tuple[np.ndarray, np.ndarray] | None = None, mid_dot: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    if mid_dot is None:
        mid_dot = _mid_rates(kin, theta_dot, s)
    if spec.link is not None:
        k = spec.link - 1
        o_dot, a_dot = mid_dot[..., k, :], theta_dot[..., k]
    else:
        w = chain.link_lengths / chain.body_length
        o_dot, a_dot = np.einsum("...ki,k->...i", mid_dot, w), theta_dot @ w
    if off is None:
        return o_dot, a_dot
    # origin = base origin + R(base angle) p: its rate adds R(base angle) (p_dot + base rate J p)
    h, dh = off
    _, angle = _base_in_head(chain, kin, spec)
    h_dot = np.einsum("...ij,...j->...i", dh, np.diff(theta_dot, axis=-1))  # rdot_j = theta_dot_{j+1} - ..._j
    rel = h_dot[..., :2] + a_dot[..., None] * _perp(np.broadcast_to(h[..., :2], h_dot[..., :2].shape))
    return o_dot + _rotate(rel[..., None, :], angle)[..., 0, :], a_dot + h_dot[..., 2]


@dataclass(frozen=True)
class LinkPoses:
    """Link midpoints and orientations, each (..., L)."""

    x: np.ndarray
    y: np.ndarray
    angle: np.ndarray


@dataclass(frozen=True)
class ElementPoints:
    """RFT elements: midpoints, tangent angles and lengths, each (..., E), E = L * m."""

    x: np.ndarray
    y: np.ndarray
    angle: np.ndarray
    length: np.ndarray


def _mid_rates(kin: _HeadKinematics, theta_dot: np.ndarray, s: np.ndarray) -> np.ndarray:
    """(..., L, 2) link midpoint velocities in the head frame (head held still; :func:`_link_rates`)."""
    return _perp(theta_dot[..., None] * kin.mid - s)


def _to_frame(kin: _HeadKinematics, origin: np.ndarray, angle: np.ndarray, pts: np.ndarray,
              cs: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Head-frame points in the frame at (origin, angle); ``cs``: (cos, sin) of -angle if computed."""
    return _rotate(pts - origin[..., None, :], -angle, cs)


def frame_pose(
    chain: Chain, r: np.ndarray, frame: str | FrameSpec, relative_to: str | FrameSpec = "head"
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pose (x, y, angle) of body frame ``frame`` expressed in body frame ``relative_to``."""
    r = check_joint_angles(chain, r)
    kin = _head_kinematics(chain, r)
    a_o, a_th = _frame_in_head(chain, kin, parse_frame(frame, chain.n_links))
    b_o, b_th = _frame_in_head(chain, kin, parse_frame(relative_to, chain.n_links))
    p = _rotate((a_o - b_o)[..., None, :], -b_th)[..., 0, :]
    return p[..., 0], p[..., 1], a_th - b_th


def link_poses(chain: Chain, r: np.ndarray, frame: str | FrameSpec = "head") -> LinkPoses:
    """Midpoint and orientation of every link, in the chosen body frame."""
    r = check_joint_angles(chain, r)
    kin = _head_kinematics(chain, r)
    origin, angle = _frame_in_head(chain, kin, parse_frame(frame, chain.n_links))
    mid = _to_frame(kin, origin, angle, kin.mid)
    return LinkPoses(mid[..., 0], mid[..., 1], kin.theta - angle[..., None])


def element_points(chain: Chain, r: np.ndarray, frame: str | FrameSpec = "head") -> ElementPoints:
    """RFT element midpoints, tangent angles and lengths, in the chosen body frame."""
    poses = link_poses(chain, r, frame)
    m = chain.elements_per_link
    ang = np.repeat(poses.angle, m, axis=-1)
    d = chain.element_offsets
    x = np.repeat(poses.x, m, axis=-1) + d * np.cos(ang)
    y = np.repeat(poses.y, m, axis=-1) + d * np.sin(ang)
    length = np.broadcast_to(chain.element_lengths, x.shape)
    return ElementPoints(x, y, ang, length)


def link_shape_velocity(
    chain: Chain, r: np.ndarray, rdot: np.ndarray, frame: str | FrameSpec = "head"
) -> tuple[LinkPoses, np.ndarray, np.ndarray]:
    """Links in the frame, their midpoint velocities (..., L, 2) and angular rates (..., L)
    relative to the frame due to rdot (frame held still, frame coordinates).

    A point at signed distance d from link k's midpoint along the link moves with
    v_mid + d * omega_k * (-sin, cos)(angle_k): the element velocities of
    :func:`element_shape_velocity` follow from these link terms.
    """
    r = check_joint_angles(chain, r)
    rdot = check_joint_angles(chain, rdot, "joint velocities")
    r, rdot = np.broadcast_arrays(r, rdot)
    return _shape_velocity(chain, _head_kinematics(chain, r), parse_frame(frame, chain.n_links), rdot)


def link_shape_jacobian(
    chain: Chain, r: np.ndarray, frame: str | FrameSpec = "head"
) -> tuple[LinkPoses, np.ndarray, np.ndarray]:
    """Links in the frame and, per unit rate of each joint, their midpoint velocities (..., L, J, 2)
    and angular rates (..., L, J): :func:`link_shape_velocity` at every unit joint rate at once,
    with the chain's geometry evaluated once (the unit rates broadcast over it)."""
    r = check_joint_angles(chain, r)
    kin = _head_kinematics(chain, r)
    one = _HeadKinematics(kin.theta[..., None, :], kin.mid[..., None, :, :], kin.joints[..., None, :, :])
    poses, v, om = _shape_velocity(chain, one, parse_frame(frame, chain.n_links), np.eye(chain.n_joints))
    v = np.swapaxes(v, -3, -2)  # (..., J, L, 2) -> (..., L, J, 2)
    om = np.swapaxes(np.broadcast_to(om, v.shape[:-3] + om.shape[-2:]), -1, -2)
    return LinkPoses(poses.x[..., 0, :], poses.y[..., 0, :], poses.angle[..., 0, :]), v, om


def _shape_velocity(
    chain: Chain, kin: _HeadKinematics, spec: FrameSpec, rdot: np.ndarray
) -> tuple[LinkPoses, np.ndarray, np.ndarray]:
    """link_shape_velocity from the head-frame geometry ``kin`` (broadcast against rdot)."""
    theta_dot, s = _link_rates(chain, kin, rdot)
    off = _offset_of(spec, kin)
    origin, angle = _frame_in_head(chain, kin, spec, off)
    mid_dot = _mid_rates(kin, theta_dot, s)
    origin_dot, angle_dot = _frame_rates_in_head(chain, kin, spec, theta_dot, s, off, mid_dot)
    back = _cos_sin(-angle)  # both rotations into the frame
    p = _to_frame(kin, origin, angle, kin.mid, back)
    v = _rotate(mid_dot - origin_dot[..., None, :], -angle, back) - angle_dot[..., None, None] * _perp(p)
    poses = LinkPoses(p[..., 0], p[..., 1], kin.theta - angle[..., None])
    return poses, v, theta_dot - angle_dot[..., None]


def element_shape_velocity(
    chain: Chain, r: np.ndarray, rdot: np.ndarray, frame: str | FrameSpec = "head"
) -> tuple[ElementPoints, np.ndarray]:
    """Elements in the frame, and (..., E, 2) their velocity relative to the frame due to rdot.

    The velocity is that of each material element seen from the body frame (frame held still),
    expressed in frame coordinates; r and rdot broadcast against each other.
    """
    poses, v_mid, omega = link_shape_velocity(chain, r, rdot, frame)
    m = chain.elements_per_link
    ang = np.repeat(poses.angle, m, axis=-1)
    d = chain.element_offsets
    c, s = np.cos(ang), np.sin(ang)
    pts = ElementPoints(
        np.repeat(poses.x, m, axis=-1) + d * c,
        np.repeat(poses.y, m, axis=-1) + d * s,
        ang,
        np.broadcast_to(chain.element_lengths, ang.shape),
    )
    spin = d * np.repeat(omega, m, axis=-1)  # a point d along a link turning at omega
    v = np.repeat(v_mid, m, axis=-2) + np.stack([-spin * s, spin * c], axis=-1)
    return pts, v


# ----------------------------------------------------------------------------- world placement


def _check_pose(g: np.ndarray) -> np.ndarray:
    g = np.asarray(g, dtype=float)
    if g.ndim == 0 or g.shape[-1] != 3:
        raise ChainError(f"a planar pose g must be (..., 3) = (x, y, alpha), got shape {g.shape}")
    if not np.all(np.isfinite(g)):
        raise ChainError("pose g contains NaN or infinite values")
    return g


def to_world(
    g: np.ndarray, x: np.ndarray, y: np.ndarray, angle: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Place body-frame points/poses (..., n) in the world, given the frame's world pose g (..., 3)."""
    g = _check_pose(g)
    gx, gy, ga = (g[..., i, None] for i in range(3))
    c, s = np.cos(ga), np.sin(ga)
    return gx + c * x - s * y, gy + s * x + c * y, angle + ga


def world_link_poses(
    chain: Chain, r: np.ndarray, g: np.ndarray, frame: str | FrameSpec = "head"
) -> LinkPoses:
    """World poses of all links, given the world pose g = (x, y, alpha) of the body frame."""
    p = link_poses(chain, r, frame)
    return LinkPoses(*to_world(g, p.x, p.y, p.angle))


def link_segments(
    chain: Chain, r: np.ndarray, frame: str | FrameSpec = "head", g: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(head_end, tail_end), each (..., L, 2): link end points in the frame (or world if g given)."""
    p = link_poses(chain, r, frame) if g is None else world_link_poses(chain, r, g, frame)
    half = 0.5 * chain.link_lengths
    u = np.stack([np.cos(p.angle), np.sin(p.angle)], axis=-1)
    mid = np.stack([p.x, p.y], axis=-1)
    return mid + half[:, None] * u, mid - half[:, None] * u


def world_frame_pose(
    chain: Chain, r: np.ndarray, g: np.ndarray, frame: str | FrameSpec, target: str | FrameSpec
) -> np.ndarray:
    """World pose (..., 3) of body frame ``target`` given the world pose g of body frame ``frame``."""
    x, y, a = frame_pose(chain, r, target, relative_to=frame)
    wx, wy, wa = to_world(g, x[..., None], y[..., None], a[..., None])
    return np.stack([wx[..., 0], wy[..., 0], wa[..., 0]], axis=-1)


def closest_on_segments(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closest points of segments a-b (L, 2) to points p (K, 2): (t (L, K), q (L, K, 2))."""
    ab = b - a  # (L, 2)
    ap = p[None, :, :] - a[:, None, :]  # (L, K, 2)
    den = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12)
    t = np.clip(np.einsum("lkj,lj->lk", ap, ab) / den[:, None], 0.0, 1.0)
    q = a[:, None, :] + t[..., None] * ab[:, None, :]
    return t, q


def capsule_post_gaps(
    a: np.ndarray, b: np.ndarray, half_width: float, posts: np.ndarray, radius: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Surface-to-surface clearance of link capsules a-b (L, 2) of ``half_width`` to circular posts (K, 2).

    Returns (t (L, K), q (L, K, 2), gap (L, K)): the closest midline points q = a + t (b - a) and
    gap = |q - post| - half_width - radius (m, < 0 = overlapping). The one contact geometry of the
    simulator (oal_sim.contacts) and of lab perception (oal_control.perception.lab).
    """
    t, q = closest_on_segments(posts, a, b)
    rel = q - posts[None, :, :]
    gap = np.hypot(rel[..., 0], rel[..., 1]) - half_width - radius
    return t, q, gap
