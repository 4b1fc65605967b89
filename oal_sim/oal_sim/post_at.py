"""`--post-at I0:SIDE[:PHASE]`: one post touching link I0 of the body in the gait's shape at PHASE.

The scenario of the paper's single-obstacle model (Sec. "Modeling interaction with one
obstacle"): the body starts in the gait's shape at phase PHASE (no ramp), its body frame
at the world origin heading +x, and one post of radius R touches link I0 (1 = head) at the
link's midpoint on its SIDE (left = +y of the link), clearance exactly 0. PHASE defaults to
the contact phase stored with the gait (the ``prediction`` of the optimized gaits in
config/gaits/optimized.yaml: the refined gaits' designed phase, 0 for the lattice tables,
whose first sample starts the contact stroke), else 0.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from oal_description.arena import Arena
from oal_description.chain import Chain, link_segments
from oal_description.robot import Robot
from oal_sim.contacts import find_contacts

SIDES = ("left", "right")
#: the paper-scale post of config/arenas/single_post.yaml, in body lengths
DEFAULT_RADIUS_BL = 0.03


class PostAtError(ValueError):
    """A malformed --post-at spec, or a post that cannot touch the link alone."""


@dataclass(frozen=True)
class PostAt:
    link: int  # 1-based, 1 = head
    side: str  # "left" or "right"
    phase: float | None  # fraction of the cycle in [0, 1), None = the gait's contact phase


def parse_post_at(spec: str, n_links: int) -> PostAt:
    """Parse "I0:SIDE[:PHASE]"; errors say what is allowed."""
    parts = spec.split(":")
    allowed = f"I0:SIDE[:PHASE] with I0 in 1..{n_links}, SIDE in {'|'.join(SIDES)}, PHASE in [0, 1)"
    if len(parts) not in (2, 3):
        raise PostAtError(f"--post-at {spec!r}: expected {allowed}")
    try:
        link = int(parts[0])
    except ValueError:
        raise PostAtError(
            f"--post-at {spec!r}: link {parts[0]!r} is not an integer; expected {allowed}"
        ) from None
    if not 1 <= link <= n_links:
        raise PostAtError(f"--post-at {spec!r}: link {link} is not in 1..{n_links}")
    side = parts[1].lower()
    if side not in SIDES:
        raise PostAtError(f"--post-at {spec!r}: side {parts[1]!r} is not {' or '.join(SIDES)}")
    phase: float | None = None
    if len(parts) == 3:
        try:
            phase = float(parts[2])
        except ValueError:
            raise PostAtError(f"--post-at {spec!r}: phase {parts[2]!r} is not a number") from None
        if not (math.isfinite(phase) and 0.0 <= phase < 1.0):
            raise PostAtError(f"--post-at {spec!r}: phase {phase} is not in [0, 1)")
    return PostAt(link, side, phase)


def contact_phase(post: PostAt, prediction: Mapping[str, Any] | None = None) -> float:
    """The phase of the scenario: the given one, else the gait's stored contact phase, else 0."""
    if post.phase is not None:
        return post.phase
    stored = (prediction or {}).get("contact_phase")
    return float(stored) % 1.0 if stored is not None else 0.0


def post_at_arena(
    robot: Robot, post: PostAt, r: np.ndarray, radius_m: float | None = None, frame: str = "com-mean"
) -> Arena:
    """The one-post arena: the body (frame at the origin, heading +x) in shape r touches the post."""
    chain = Chain.from_robot(robot)
    radius = DEFAULT_RADIUS_BL * robot.body_length_m if radius_m is None else float(radius_m)
    if not (math.isfinite(radius) and radius > 0):
        raise PostAtError(f"post radius must be > 0 m, got {radius_m!r}")
    head, tail = link_segments(chain, np.asarray(r, dtype=float), frame, np.zeros(3))
    i = post.link - 1
    u = head[i] - tail[i]
    left = np.array([-u[1], u[0]]) / float(np.hypot(*u))
    sign = 1.0 if post.side == "left" else -1.0
    centre = 0.5 * (head[i] + tail[i]) + sign * left * (0.5 * robot.width_m + radius)
    cs = find_contacts(head, tail, 0.5 * robot.width_m, centre[None, :], radius, np.zeros((0, 2, 2)), np.inf)
    others = cs.gap[cs.link_index != i]
    if others.size and others.min() < -1e-9:
        k = int(cs.link_index[cs.link_index != i][np.argmin(others)]) + 1
        raise PostAtError(
            f"a post touching link {post.link} on the {post.side} in this shape would be "
            f"{-others.min() * 1000:.1f} mm inside link {k}; choose another phase or side"
        )
    return Arena(
        name=f"post_at_{post.link}_{post.side}",
        description=f"one post (radius {radius:.4f} m) touching link {post.link} on the {post.side}",
        posts=centre[None, :].copy(),
        post_radius_m=radius,
        walls=np.zeros((0, 2, 2)),
        start_pose=(0.0, 0.0, 0.0),
    )
