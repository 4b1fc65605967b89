"""The batch simulator's displacement metric measured from a trial bag: each cycle's forward advance of
the body frame along that cycle's own start heading (issue 20's ROS-against-batch comparison).

The trial analysis (``metrics.displacement_per_cycle_bl``, the paper's) projects the marker centroid on
one axis, the mean heading of the whole trial; the batch closed loop and the benchmark
(``oal_description.chain.start_frame_displacement``) measure the "com-mean" body frame of each cycle's start
along its own heading. On a turning trajectory the two differ by tenths of a BL per cycle, so a ROS run
is compared with a batch run only in one metric: this one, from the robot's chain fitted to the bag's
midline at each cycle boundary (oal_tracking.midline.fit_chain, as lab perception fits it).
"""

from __future__ import annotations

import numpy as np

from oal_description.chain import Chain, start_frame_displacement
from oal_description.robot import Robot
from oal_tracking.midline import MidlineError, fit_chain
from oal_tracking.trials import metrics as M


class StartFrameError(ValueError):
    """The bag cannot give the metric (no midline near a cycle boundary, a fit failed); says which."""


def pose_at(ml: M.MidlineSeries, t: float, chain: Chain, max_gap_s: float = 0.05) -> np.ndarray:
    """The com-mean body frame pose (x, y, heading) fitted to the midline frame nearest t."""
    if ml.t.size == 0:
        raise StartFrameError("the bag has no midline frame")
    k = int(np.argmin(np.abs(ml.t - t)))
    if abs(float(ml.t[k]) - t) > max_gap_s:
        raise StartFrameError(f"no midline frame within {max_gap_s:g} s of t={t:.3f} s (nearest "
                              f"{float(ml.t[k]):.3f} s)")
    xy = ml.points[k]
    ok = np.all(np.isfinite(xy), axis=1)
    xyz = np.concatenate([np.where(ok[:, None], xy, 0.0), np.zeros((len(xy), 1))], axis=1)
    try:
        fit = fit_chain(xyz, ml.marker_s, chain, valid=ok)
    except MidlineError as exc:
        raise StartFrameError(f"chain fit at t={float(ml.t[k]):.3f} s: {exc}") from None
    return np.asarray(fit.pose, dtype=float)


def start_frame_displacement_per_cycle_bl(ml: M.MidlineSeries, cycles: list[M.Cycle],
                                          robot: Robot) -> np.ndarray:
    """(cycles,) forward advance of each cycle along its start heading, in BL (the batch's metric)."""
    chain = Chain.from_robot(robot)
    out = []
    for c in cycles:
        a, b = pose_at(ml, c.t_start, chain), pose_at(ml, c.t_end, chain)
        out.append(float(start_frame_displacement(a, b)[0]) / robot.body_length_m)
    return np.array(out)
