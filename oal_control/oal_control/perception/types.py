"""What perception hands the decision (Contract 1 of issue 20): sensed contacts and one percept per update.

Link numbering: `link` is a 0-based index, 0 = head link ... n_links-1 = tail link (robot.yaml order,
docs/conventions.md: arrays are 0-based); the paper's i0 is 1-based from the head, i0 = link + 1
(docs/perception.md).
Side: +1 the post on the body's left, -1 on its right, in the body frame (x forward, y left, REP 103).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SOURCES = ("lab", "proprioceptive")


@dataclass(frozen=True)
class SensedContact:
    """One post touching one link, as perception sensed it."""

    link: int  # 0 = head link ... n_links-1 = tail (robot.yaml order)
    side: int  # +1 the post on the body's left, -1 on its right (body frame, REP 103)
    post: int | None  # index in the post map (lab sensing), None when unknown (proprioception)
    t: float  # s, time the contact was first sensed


@dataclass(frozen=True)
class Percept:
    """Everything one perception update knows about the posts around the body."""

    t: float  # s
    contacts: tuple[SensedContact, ...]
    posts_ahead: np.ndarray  # (k, 2) m, post centres in the body frame (x forward, y left), nearest first
    clearance: np.ndarray | None  # (n_posts, n_links) m, surface-to-surface; None without a post map
    valid: bool  # False: no usable data (mocap dropout, stale joint states)
    source: str  # "lab" | "proprioceptive"
