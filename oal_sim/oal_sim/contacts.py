"""Contact geometry between the robot's links (capsules) and the arena's posts and walls.

Gap, normal and the exactness of the candidate sets: docs/simulator.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from oal_description.chain import capsule_post_gaps, closest_on_segments

POST, WALL = 0, 1
_EPS = 1e-12


@dataclass(frozen=True, eq=False)
class ContactSet:
    """Contacts of one configuration (arrays of length m)."""

    link_index: np.ndarray  # (m,) int, 0 = head link
    s: np.ndarray  # (m,) arc offset of the point from the link's head-side end (m)
    kind: np.ndarray  # (m,) POST or WALL
    obstacle: np.ndarray  # (m,) index into arena.posts or arena.walls
    gap: np.ndarray  # (m,) signed clearance (m)
    normal: np.ndarray  # (m, 2) unit, obstacle -> robot
    point: np.ndarray  # (m, 2) robot midline point (world)

    def __len__(self) -> int:
        return int(self.gap.shape[0])

    def subset(self, mask: np.ndarray) -> ContactSet:
        return ContactSet(self.link_index[mask], self.s[mask], self.kind[mask], self.obstacle[mask],
                          self.gap[mask], self.normal[mask], self.point[mask])

    @staticmethod
    def empty() -> ContactSet:
        z = np.zeros(0)
        zi = np.zeros(0, dtype=int)
        return ContactSet(zi, z, zi, zi, z, np.zeros((0, 2)), np.zeros((0, 2)))

    @staticmethod
    def concat(sets: list[ContactSet]) -> ContactSet:
        sets = [c for c in sets if len(c)]
        if not sets:
            return ContactSet.empty()
        if len(sets) == 1:
            return sets[0]
        return ContactSet(*(np.concatenate([getattr(c, f) for c in sets]) for f in
                            ("link_index", "s", "kind", "obstacle", "gap", "normal", "point")))


def _unit(v: np.ndarray, fallback: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    d = np.hypot(v[..., 0], v[..., 1])
    safe = d > _EPS
    n = np.where(safe[..., None], v / np.where(safe, d, 1.0)[..., None], fallback)
    return d, n


def post_contacts(a: np.ndarray, b: np.ndarray, half_width: float, posts: np.ndarray, radius: float,
                  margin: float) -> ContactSet:
    """Link-vs-post contacts with gap < margin (the dropped ones: docs/simulator.md)."""
    if posts.shape[0] == 0:
        return ContactSet.empty()
    reach = half_width + radius + margin
    ends = np.concatenate([a, b])
    lo, hi = ends.min(axis=0) - reach, ends.max(axis=0) + reach
    px, py = posts[:, 0], posts[:, 1]
    near = np.flatnonzero((px >= lo[0]) & (px <= hi[0]) & (py >= lo[1]) & (py <= hi[1]))
    if near.size == 0:
        return ContactSet.empty()
    c = posts[near]
    t, q, gap = capsule_post_gaps(a, b, half_width, c, radius)  # (L, K)
    rel = q - c[None, :, :]
    keep = gap < margin
    keep[:-1] &= t[:-1] < 1.0 - 1e-12  # a joint's post is the next link's (its t = 0)
    li, ki = np.nonzero(keep)
    if li.size == 0:
        return ContactSet.empty()
    ab = b - a
    lengths = np.hypot(ab[:, 0], ab[:, 1])
    # a centre on the midline (deep penetration) falls back to the link's left normal
    left = np.stack([-ab[li, 1], ab[li, 0]], axis=1) / np.maximum(lengths[li], _EPS)[:, None]
    _, n = _unit(rel[li, ki], left)
    return ContactSet(
        link_index=li, s=t[li, ki] * lengths[li], kind=np.full(li.size, POST),
        obstacle=near[ki], gap=gap[li, ki], normal=n, point=q[li, ki],
    )


def wall_contacts(a: np.ndarray, b: np.ndarray, half_width: float, walls: np.ndarray,
                  margin: float, centroid: np.ndarray) -> ContactSet:
    """Midline-vertex-vs-wall and wall-end-vs-link contacts with gap < margin."""
    if walls.shape[0] == 0:
        return ContactSet.empty()
    n_links = a.shape[0]
    ab = b - a
    lengths = np.hypot(ab[:, 0], ab[:, 1])
    verts = np.concatenate([a, b[-1:]], axis=0)  # (L+1, 2) head tip, joints, tail tip
    v_link = np.concatenate([np.arange(n_links), [n_links - 1]])
    v_s = np.concatenate([np.zeros(n_links), [lengths[-1]]])
    # vertices against walls: closest points of each wall to each vertex
    t, q = closest_on_segments(verts, walls[:, 0], walls[:, 1])  # (M, V)
    rel = verts[None, :, :] - q
    gap = np.hypot(rel[..., 0], rel[..., 1]) - half_width
    wi, vi = np.nonzero(gap < margin)
    toward = centroid[None, :] - q[wi, vi]  # fallback normal when a vertex lies on a wall
    _, n = _unit(rel[wi, vi], toward / np.maximum(np.hypot(toward[:, 0], toward[:, 1]), _EPS)[:, None])
    out = [ContactSet(link_index=v_link[vi].astype(int), s=v_s[vi], kind=np.full(vi.size, WALL),
                      obstacle=wi.astype(int), gap=gap[wi, vi], normal=n, point=verts[vi])]
    # wall end points against link interiors
    ends = walls.reshape(-1, 2)
    t2, q2 = closest_on_segments(ends, a, b)  # (L, 2M)
    rel2 = q2 - ends[None, :, :]
    gap2 = np.hypot(rel2[..., 0], rel2[..., 1]) - half_width
    li, ei = np.nonzero((gap2 < margin) & (t2 > 1e-12) & (t2 < 1.0 - 1e-12))
    left = np.stack([-ab[li, 1], ab[li, 0]], axis=1) / np.maximum(lengths[li], _EPS)[:, None]
    _, n2 = _unit(rel2[li, ei], left)
    out.append(ContactSet(link_index=li.astype(int), s=t2[li, ei] * lengths[li], kind=np.full(li.size, WALL),
                          obstacle=(ei // 2).astype(int), gap=gap2[li, ei], normal=n2, point=q2[li, ei]))
    return ContactSet.concat(out)


def find_contacts(a: np.ndarray, b: np.ndarray, half_width: float, posts: np.ndarray, radius: float,
                  walls: np.ndarray, margin: float) -> ContactSet:
    """All contact candidates with gap < margin between links a-b (world) and the obstacles."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    posts_cs = post_contacts(a, b, half_width, np.asarray(posts, dtype=float).reshape(-1, 2), radius, margin)
    walls = np.asarray(walls, dtype=float).reshape(-1, 2, 2)
    if walls.shape[0] == 0:
        return posts_cs
    centroid = 0.5 * (a + b).mean(axis=0)
    return ContactSet.concat([posts_cs, wall_contacts(a, b, half_width, walls, margin, centroid)])


def clearance(a: np.ndarray, b: np.ndarray, half_width: float, posts: np.ndarray, radius: float,
              walls: np.ndarray) -> float:
    """Smallest signed clearance between the robot and any obstacle (inf if none)."""
    cs = find_contacts(a, b, half_width, posts, radius, walls, margin=np.inf)
    return float(cs.gap.min()) if len(cs) else float("inf")
