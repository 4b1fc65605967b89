"""One-post results in another body frame: a closed cycle's net motion (exact: conjugation by the
frame offset) and the lattice's forward row V1 (the exact frame change of the constrained connection).

The one-post model integrates the com-mean frame's world pose. A frame moved by a shape-dependent
offset h(w) (minimum perturbation coordinates) has, over a closed cycle from shape w0, the net
motion h(w0)^-1 g h(w0): its forward and lateral components change, the turn does not
(docs/min-perturbation.md).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from oal_description.chain import frame_pose
from oal_description.modes import joint_angles
from oal_gait.mechanics.connection import Model
from oal_gait.mechanics.min_perturbation import OffsetField, se2_inverse, transform_connection
from oal_gait.mechanics.reconstruction import TWO_PI, GaitPath, se2_compose
from oal_gait.obstacles.one_post import ClosedCycle
from oal_gait.obstacles.post_model import PostFields


def net_in_frame(g: np.ndarray, w0: np.ndarray, offset: OffsetField | None) -> np.ndarray:
    """Net motion (x, y, alpha) of a closed cycle from shape w0 in the offset frame (identity: None)."""
    if offset is None:
        return np.asarray(g, dtype=float)
    h0 = offset.at(np.asarray(w0, dtype=float))[0]
    return np.asarray(se2_compose(se2_compose(se2_inverse(h0), np.asarray(g, dtype=float)), h0))


def cycle_in_frame(
    cycle: ClosedCycle, path: GaitPath, body_length: float, offset: OffsetField | None
) -> ClosedCycle:
    """The cycle with forward_bl, lateral_bl, turn_rad of the offset frame (the poses stay com-mean)."""
    if offset is None:
        return cycle
    w0 = np.asarray(path.position(np.array(TWO_PI * cycle.contact_phase)))
    g = net_in_frame(cycle.centroid[-1], w0, offset)
    return dataclasses.replace(
        cycle,
        forward_bl=float(g[0] / body_length),
        lateral_bl=float(g[1] / body_length),
        turn_rad=float(g[2]),
    )


def frame_offset_from(model: Model, frame_model: Model, i0: int, w: np.ndarray,
                      step: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Pose k(w) (..., 3) of ``frame_model``'s body frame in link i0's frame, and dk/dw (..., 3, 2)
    (central differences of the exact kinematics)."""
    spec = frame_model.frame_spec
    base = f"link:{int(i0)}"

    def pose(x: np.ndarray) -> np.ndarray:
        return np.stack(frame_pose(model.chain, joint_angles(model.basis, x), spec, base), axis=-1)

    d = np.eye(2) * step
    dk = np.stack([(pose(w + d[k]) - pose(w - d[k])) / (2 * step) for k in range(2)], axis=-1)
    return pose(w), dk


def fields_in_frame(model: Model, fields: PostFields, frame_model: Model) -> PostFields:
    """The post fields with V1 (and its rotation row) measured in ``frame_model``'s body frame: the
    constrained connection (x, held y = 0, theta rows in link i0's frame) moved by the exact frame
    change A' = Ad_{k^-1} A + k^-1 dk. V2 and the contact force stay those of the contact link."""
    w = np.stack(np.meshgrid(fields.w1, fields.w2, indexing="ij"), axis=-1)
    k, dk = frame_offset_from(model, frame_model, fields.i0, w)
    a = np.stack([fields.v1, np.zeros_like(fields.v1), fields.v1_theta], axis=-2)
    moved = transform_connection(a, k, dk)
    return dataclasses.replace(fields, v1=moved[..., 0, :], v1_theta=moved[..., 2, :])
