"""A named arena as the lab sets it up: post centres in metres and a printable 1:1 floor template.

Everything is in the arena's world frame, which is the mocap world frame (x forward, y left, z up;
`oal_tracking/frames.py` maps it to Motive's axes). The template is an SVG (or PDF) whose lengths
are millimetres on paper: the posts (outline and centre cross), the world origin with its x and y
axes, the robot's straight start pose with its heading arrow, and a scale bar to check the print
(the same drawing as PDF: `oal_tracking/arena_pdf.py`, matplotlib being no robot-side dependency).
Layout and reasoning: docs/arenas.md ("Setting up an arena in the lab").
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Any

import numpy as np

from oal_description.arena import Arena, start_midline

#: Paper margin around the obstacles, the start pose and the origin (m).
DEFAULT_MARGIN_M = 0.12
#: Length of the printed scale bar (m) and of the origin's axis arrows (m).
SCALE_BAR_M = 0.5
AXIS_M = 0.1
MM_PER_M = 1000.0


@dataclass(frozen=True)
class Sheet:
    """The paper: world rectangle [x0, x1] x [y0, y1] (m) drawn at 1:1, SVG user unit = 1 mm."""

    x0: float
    x1: float
    y0: float
    y1: float

    @property
    def width_mm(self) -> float:
        return (self.x1 - self.x0) * MM_PER_M

    @property
    def height_mm(self) -> float:
        return (self.y1 - self.y0) * MM_PER_M

    def to_paper(self, x: float, y: float) -> tuple[float, float]:
        """World (m) -> paper (mm from the top-left corner, y down)."""
        return (x - self.x0) * MM_PER_M, (self.y1 - y) * MM_PER_M


def sheet_for(arena: Arena, body_length_m: float, margin_m: float = DEFAULT_MARGIN_M) -> Sheet:
    """The smallest sheet holding the obstacles, the straight start pose, the origin and the scale bar."""
    if not (math.isfinite(margin_m) and margin_m >= 0):
        raise ValueError(f"margin must be a length >= 0 m, got {margin_m!r}")
    xmin, xmax, ymin, ymax = arena.bounds()
    tail, head = start_midline(arena.start_pose, body_length_m)
    xs = [xmin, xmax, tail[0], head[0], 0.0, AXIS_M]
    ys = [ymin, ymax, tail[1], head[1], 0.0, AXIS_M]
    x0, x1 = min(xs) - margin_m, max(xs) + margin_m
    y0, y1 = min(ys) - margin_m, max(ys) + margin_m
    x1 = max(x1, x0 + SCALE_BAR_M + 2 * margin_m)  # room for the scale bar along the bottom edge
    return Sheet(x0, x1, y0 - 0.08, y1)  # 8 cm more at the bottom for the scale bar and legend


def arena_table(arena: Arena, body_length_m: float) -> dict[str, Any]:
    """Post centres, radius, walls and the start pose (metres, radians) of an arena (people, scripts)."""
    x, y, h = arena.start_pose
    tail, head = start_midline(arena.start_pose, body_length_m)
    return {
        "name": arena.name,
        "seed": arena.seed,
        "frame": "world: the mocap world frame (x forward, y left, z up), metres",
        "post_radius_m": float(arena.post_radius_m),
        "posts": [{"id": k + 1, "x": float(px), "y": float(py)} for k, (px, py) in enumerate(arena.posts)],
        "walls": [[[float(v) for v in p] for p in seg] for seg in arena.walls],
        "start": {"x": float(x), "y": float(y), "heading": float(h),
                  "tail": [float(v) for v in tail], "head": [float(v) for v in head]},
        "removed_at_start": int(arena.removed_at_start),
    }


def _el(parent: ET.Element, tag: str, **attrs: str) -> ET.Element:
    return ET.SubElement(parent, tag, attrs)


def _n(v: float) -> str:
    """A length in mm to the micrometre, without trailing zeros."""
    text = f"{v:.3f}".rstrip("0").rstrip(".")
    return "0" if text in ("", "-0") else text


def _line(parent: ET.Element, a: tuple[float, float], b: tuple[float, float], **attrs: str) -> ET.Element:
    return _el(parent, "line", x1=_n(a[0]), y1=_n(a[1]), x2=_n(b[0]), y2=_n(b[1]), **attrs)


def _text(parent: ET.Element, p: tuple[float, float], text: str, size_mm: float = 4.0, **attrs: str) -> None:
    el = _el(parent, "text", x=_n(p[0]), y=_n(p[1]), **{"font-size": _n(size_mm)},
                       **{"font-family": "sans-serif"}, **attrs)
    el.text = text


def _arrow(parent: ET.Element, sheet: Sheet, start: np.ndarray, end: np.ndarray, **attrs: str) -> None:
    """A line from start to end (world, m) with a 12 mm head at end."""
    a, b = sheet.to_paper(*start), sheet.to_paper(*end)
    _line(parent, a, b, **attrs)
    d = np.subtract(b, a)
    d = d / max(float(np.hypot(*d)), 1e-9)
    for turn in (+1, -1):
        c, s = math.cos(turn * 2.7), math.sin(turn * 2.7)
        tip = (b[0] + 12 * (c * d[0] - s * d[1]), b[1] + 12 * (s * d[0] + c * d[1]))
        _line(parent, b, tip, **attrs)


def template_svg(arena: Arena, body_length_m: float, margin_m: float = DEFAULT_MARGIN_M) -> str:
    """The 1:1 floor template of an arena as SVG text (width and height in mm; one user unit = 1 mm)."""
    sheet = sheet_for(arena, body_length_m, margin_m)
    w, h = sheet.width_mm, sheet.height_mm
    svg = ET.Element("svg", xmlns="http://www.w3.org/2000/svg", width=f"{_n(w)}mm", height=f"{_n(h)}mm",
                     viewBox=f"0 0 {_n(w)} {_n(h)}")
    svg.set("data-frame", "world (mocap) frame, x forward (right on the sheet), y left (up on the sheet)")
    title = _el(svg, "title")
    title.text = f"arena {arena.name} (seed {arena.seed}): 1:1 floor template"
    thin = {"stroke": "black", "stroke-width": "0.3", "fill": "none"}

    grid = _el(svg, "g", id="grid", stroke="#bbbbbb", **{"stroke-width": "0.2"})
    for gx in np.arange(math.ceil(sheet.x0 * 10), math.floor(sheet.x1 * 10) + 1) / 10:
        _line(grid, sheet.to_paper(gx, sheet.y0), sheet.to_paper(gx, sheet.y1))
    for gy in np.arange(math.ceil(sheet.y0 * 10), math.floor(sheet.y1 * 10) + 1) / 10:
        _line(grid, sheet.to_paper(sheet.x0, gy), sheet.to_paper(sheet.x1, gy))

    walls = _el(svg, "g", id="walls")
    for k, seg in enumerate(arena.walls):
        _line(walls, sheet.to_paper(*seg[0]), sheet.to_paper(*seg[1]), id=f"wall-{k + 1}",
              stroke="black", **{"stroke-width": "2"})

    posts = _el(svg, "g", id="posts")
    r_mm = arena.post_radius_m * MM_PER_M
    for k, (px, py) in enumerate(arena.posts):
        cx, cy = sheet.to_paper(px, py)
        g = _el(posts, "g", id=f"post-{k + 1}")
        _el(g, "circle", cx=_n(cx), cy=_n(cy), r=_n(r_mm), stroke="black", fill="#dddddd",
                      **{"stroke-width": "0.5", "class": "post", "data-x-m": repr(float(px)),
                         "data-y-m": repr(float(py))})
        _line(g, (cx - 5, cy), (cx + 5, cy), **thin)
        _line(g, (cx, cy - 5), (cx, cy + 5), **thin)
        _text(g, (cx + r_mm + 1.5, cy - 1.5), f"{k + 1}", 4.0)
        _text(g, (cx + r_mm + 1.5, cy + 3.0), f"({px:.3f}, {py:.3f})", 2.5)

    start = _el(svg, "g", id="start", stroke="#1f5fbf", fill="none")
    tail, head = start_midline(arena.start_pose, body_length_m)
    _line(start, sheet.to_paper(*tail), sheet.to_paper(*head), **{"stroke-width": "1"})
    sx, sy, sh = arena.start_pose
    u = np.array([math.cos(sh), math.sin(sh)])
    _arrow(start, sheet, np.array([sx, sy]), np.array([sx, sy]) + 0.15 * u, **{"stroke-width": "1",
                                                                                "id": "start-heading"})
    _el(start, "circle", id="start-centre", cx=_n(sheet.to_paper(sx, sy)[0]),
                  cy=_n(sheet.to_paper(sx, sy)[1]), r="3", **{"stroke-width": "0.6"})
    _text(start, (sheet.to_paper(*head)[0] + 3, sheet.to_paper(*head)[1] - 3),
          f"start: centre ({sx:.3f}, {sy:.3f}) m, heading {math.degrees(sh):.1f} deg; head here", 3.0,
          fill="#1f5fbf", stroke="none")

    origin = _el(svg, "g", id="origin", stroke="#bf1f1f", fill="none")
    ox, oy = sheet.to_paper(0.0, 0.0)
    _el(origin, "circle", id="origin-mark", cx=_n(ox), cy=_n(oy), r="2", **{"stroke-width": "0.6"})
    _arrow(origin, sheet, np.zeros(2), np.array([AXIS_M, 0.0]), id="axis-x", **{"stroke-width": "0.6"})
    _arrow(origin, sheet, np.zeros(2), np.array([0.0, AXIS_M]), id="axis-y", **{"stroke-width": "0.6"})
    _text(origin, sheet.to_paper(AXIS_M + 0.005, -0.012), "x", 4.0, fill="#bf1f1f", stroke="none")
    _text(origin, sheet.to_paper(-0.012, AXIS_M + 0.005), "y", 4.0, fill="#bf1f1f", stroke="none")
    _text(origin, (ox + 3, oy + 6), "origin (0, 0) of the mocap world", 3.0, fill="#bf1f1f", stroke="none")

    bar = _el(svg, "g", id="scale-bar", stroke="black", **{"data-length-m": repr(SCALE_BAR_M)})
    bx, by = 15.0, h - 25.0
    length = SCALE_BAR_M * MM_PER_M
    _line(bar, (bx, by), (bx + length, by), id="scale-bar-line", **{"stroke-width": "1"})
    for k in range(int(round(SCALE_BAR_M * 10)) + 1):
        _line(bar, (bx + 100.0 * k, by - 4), (bx + 100.0 * k, by + 4), **{"stroke-width": "0.5"})
    _text(bar, (bx, by + 10), f"{length:.0f} mm (ticks every 100 mm): measure it on the print; "
          f"grid lines every 100 mm of the world", 4.0, stroke="none")
    _text(svg, (bx, by + 17), f"arena {arena.name}, seed {arena.seed}: {arena.n_posts} posts of radius "
          f"{r_mm:.1f} mm; print at 100 % (1:1)", 4.0)
    ET.indent(svg, space=" ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(svg, encoding="unicode") + "\n"
