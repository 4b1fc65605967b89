"""The atlas of one-post outcomes: what one gait cycle does with one post at a place relative to the body.

For each gait of the atlas, each entry phase (fraction of the cycle) and each post position on a
grid in the body's *marker frame* (:func:`marker_frame`: centroid of the midline markers, heading
from the tail marker to the head marker; the frame a lab's mocap gives and the simulator's
markers give alike), the quasi-static simulator ran one cycle from the gait's shape at that phase
(oal_sim.control_atlas builds it) and recorded the body's displacement in the marker frame at the
start: forward and lateral (BL) and turn (rad), and whether a servo jammed. A cell whose post would
overlap the body at the start is NaN. ``free`` holds the same for no post. The file (JSON) carries
its provenance (command, model, grid, date, git commit); loading refuses a file without it.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from oal_description.configdir import config_path

#: The atlas shipped with the project.
ATLAS_FILE = config_path("control", "atlas.json")
#: Outcome channels of a cell.
CHANNELS = ("forward_bl", "lateral_bl", "turn_rad", "jammed")
PROVENANCE_KEYS = ("command", "model", "grid", "date", "git_commit")


class AtlasError(ValueError):
    """A malformed or incomplete atlas file; the message says which file and what is wrong."""


def marker_frame(xy: np.ndarray) -> np.ndarray:
    """(x, y, heading) of the marker frame of a midline (n, 2), head first: centroid, tail -> head axis."""
    p = np.asarray(xy, dtype=float)
    d = p[0] - p[-1]
    c = p.mean(axis=0)
    return np.array([c[0], c[1], math.atan2(d[1], d[0])])


def to_frame(frame: np.ndarray, points: np.ndarray) -> np.ndarray:
    """World points (k, 2) in the frame (x forward, y left)."""
    c, s = math.cos(frame[2]), math.sin(frame[2])
    d = np.asarray(points, dtype=float).reshape(-1, 2) - frame[:2]
    return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=-1)


@dataclass(frozen=True, eq=False)
class Atlas:
    """One-cycle outcomes by (gait, entry phase, post x, post y); see the module doc."""

    gaits: tuple[str, ...]
    phases: np.ndarray  # (P,) entry phases, fractions of the cycle
    x_bl: np.ndarray  # (X,) post x in the marker frame, BL
    y_bl: np.ndarray  # (Y,) post y in the marker frame, BL (left +)
    cells: np.ndarray  # (G, P, X, Y, 4) CHANNELS; NaN where the post would overlap the body
    free: np.ndarray  # (G, P, 4) the same cycle on free ground
    provenance: dict[str, Any]

    def __post_init__(self) -> None:
        g, p, x, y = len(self.gaits), self.phases.size, self.x_bl.size, self.y_bl.size
        if self.cells.shape != (g, p, x, y, len(CHANNELS)) or self.free.shape != (g, p, len(CHANNELS)):
            raise AtlasError(
                f"atlas: cells {self.cells.shape} / free {self.free.shape} do not match "
                f"{g} gaits x {p} phases x {x} x {y} posts x {len(CHANNELS)} channels"
            )
        missing = [k for k in PROVENANCE_KEYS if not self.provenance.get(k)]
        if missing:
            raise AtlasError(f"atlas: provenance lacks {missing} (need {', '.join(PROVENANCE_KEYS)})")

    def gait_index(self, gait: str) -> int:
        try:
            return self.gaits.index(gait)
        except ValueError:
            raise AtlasError(f"atlas: gait {gait!r} is not in the atlas ({', '.join(self.gaits)})") from None

    def in_grid(self, post_bl: np.ndarray) -> np.ndarray:
        """(k,) bool: the posts (k, 2) BL lie inside the grid's rectangle."""
        p = np.asarray(post_bl, dtype=float).reshape(-1, 2)
        out: np.ndarray = (
            (p[:, 0] >= self.x_bl[0]) & (p[:, 0] <= self.x_bl[-1])
            & (p[:, 1] >= self.y_bl[0]) & (p[:, 1] <= self.y_bl[-1])
        )
        return out

    def lookup(self, gi: int, pi: int, post_bl: np.ndarray) -> np.ndarray:
        """(k, 4) outcomes for posts (k, 2) BL: the nearest grid cell's (a NaN cell -> the free outcome)."""
        p = np.asarray(post_bl, dtype=float).reshape(-1, 2)
        ix = np.clip(np.rint((p[:, 0] - self.x_bl[0]) / (self.x_bl[1] - self.x_bl[0])), 0, self.x_bl.size - 1)
        iy = np.clip(np.rint((p[:, 1] - self.y_bl[0]) / (self.y_bl[1] - self.y_bl[0])), 0, self.y_bl.size - 1)
        out: np.ndarray = self.cells[gi, pi, ix.astype(int), iy.astype(int)]
        bad = np.isnan(out[:, 0])
        out[bad] = self.free[gi, pi]
        return out

    def predict(self, gi: int, pi: int, posts_bl: np.ndarray) -> np.ndarray:
        """(4,) one-cycle outcome with several posts: that of the post that changes the free cycle most.

        Posts are not summed: among sparse posts the body meets one post at a time, and the changes of
        several posts summed over-predict (measured on the design seeds, docs/closed-loop.md)."""
        p = np.asarray(posts_bl, dtype=float).reshape(-1, 2)
        p = p[self.in_grid(p)]
        base: np.ndarray = self.free[gi, pi].copy()
        if not len(p):
            return base
        cells = self.lookup(gi, pi, p)
        k = int(np.argmax(np.abs(cells[:, 0] - base[0])))
        out: np.ndarray = cells[k].copy()
        out[3] = float(cells[:, 3].max())
        return out

    # ---------------------------------------------------------------- file
    def to_dict(self) -> dict[str, Any]:
        def r(a: np.ndarray) -> Any:
            flat = [None if math.isnan(v) else v for v in np.round(a, 5).ravel().tolist()]
            for n in reversed(a.shape[1:]):  # nested lists of the array's shape, NaN as null
                flat = [flat[i:i + n] for i in range(0, len(flat), n)]
            return flat

        return {
            "provenance": self.provenance,
            "channels": list(CHANNELS),
            "gaits": list(self.gaits),
            "phases": self.phases.tolist(),
            "x_bl": self.x_bl.tolist(),
            "y_bl": self.y_bl.tolist(),
            "free": r(self.free),
            "cells": r(self.cells),
        }

    def save(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_dict(), separators=(",", ":")) + "\n")


def _array(raw: Any, key: str, where: str) -> np.ndarray:
    try:
        return np.array(raw, dtype=float)  # None -> nan
    except (TypeError, ValueError):
        raise AtlasError(f"{where}: {key!r} is not a numeric array") from None


def parse_atlas(data: Any, where: str = "atlas") -> Atlas:
    """An atlas from its JSON dict (keys of :meth:`Atlas.to_dict`, nothing else)."""
    keys = {"provenance", "channels", "gaits", "phases", "x_bl", "y_bl", "free", "cells"}
    if not isinstance(data, dict):
        raise AtlasError(f"{where}: expected a JSON object with keys {sorted(keys)}")
    unknown, missing = set(data) - keys, keys - set(data)
    if unknown or missing:
        raise AtlasError(f"{where}: unknown keys {sorted(unknown)}, missing keys {sorted(missing)}")
    if list(data["channels"]) != list(CHANNELS):
        raise AtlasError(f"{where}: channels {data['channels']} are not {list(CHANNELS)}")
    if not isinstance(data["provenance"], dict):
        raise AtlasError(f"{where}: provenance must be an object with {', '.join(PROVENANCE_KEYS)}")
    try:
        return Atlas(
            gaits=tuple(str(g) for g in data["gaits"]),
            phases=_array(data["phases"], "phases", where),
            x_bl=_array(data["x_bl"], "x_bl", where),
            y_bl=_array(data["y_bl"], "y_bl", where),
            cells=_array(data["cells"], "cells", where),
            free=_array(data["free"], "free", where),
            provenance=dict(data["provenance"]),
        )
    except AtlasError as exc:
        raise AtlasError(f"{where}: {exc}") from None


def load_atlas(path: str | Path | None = None) -> Atlas:
    """Load an atlas file (default: config/control/atlas.json)."""
    p = Path(path) if path is not None else ATLAS_FILE
    try:
        data = json.loads(p.read_text())
    except FileNotFoundError:
        raise AtlasError(f"atlas file {p} does not exist (build it with `oal control-atlas`)") from None
    except json.JSONDecodeError as exc:
        raise AtlasError(f"atlas file {p} is not JSON: {exc}") from None
    return parse_atlas(data, str(p))
