"""The 1:1 arena floor template as a one-page PDF (matplotlib): the drawing of arena_template.py."""

from __future__ import annotations

import math

import numpy as np

from oal_description.arena import Arena, start_midline
from oal_description.arena_template import AXIS_M, DEFAULT_MARGIN_M, MM_PER_M, SCALE_BAR_M, sheet_for


def template_pdf(arena: Arena, body_length_m: float, path: str, margin_m: float = DEFAULT_MARGIN_M) -> None:
    """The same template as a one-page PDF at 1:1 (page size = the sheet), drawn with matplotlib."""
    # matplotlib at first use (about 0.5 s to import)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    sheet = sheet_for(arena, body_length_m, margin_m)
    fig = plt.figure(figsize=(sheet.width_mm / 25.4, sheet.height_mm / 25.4))
    ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
    ax.set_xlim(sheet.x0, sheet.x1)
    ax.set_ylim(sheet.y0, sheet.y1)
    ax.set_aspect("equal")
    ax.axis("off")
    for gx in np.arange(math.ceil(sheet.x0 * 10), math.floor(sheet.x1 * 10) + 1) / 10:
        ax.plot([gx, gx], [sheet.y0, sheet.y1], color="#bbbbbb", lw=0.4)
    for gy in np.arange(math.ceil(sheet.y0 * 10), math.floor(sheet.y1 * 10) + 1) / 10:
        ax.plot([sheet.x0, sheet.x1], [gy, gy], color="#bbbbbb", lw=0.4)
    for seg in arena.walls:
        ax.plot(seg[:, 0], seg[:, 1], color="black", lw=4)
    for k, (px, py) in enumerate(arena.posts):
        ax.add_patch(Circle((px, py), arena.post_radius_m, facecolor="#dddddd", edgecolor="black", lw=1))
        ax.plot([px - 0.005, px + 0.005], [py, py], color="black", lw=0.6)
        ax.plot([px, px], [py - 0.005, py + 0.005], color="black", lw=0.6)
        ax.text(px + arena.post_radius_m + 0.002, py + 0.002, f"{k + 1}", fontsize=11)
        ax.text(px + arena.post_radius_m + 0.002, py - 0.006, f"({px:.3f}, {py:.3f})", fontsize=7)
    tail, head = start_midline(arena.start_pose, body_length_m)
    sx, sy, sh = arena.start_pose
    ax.plot([tail[0], head[0]], [tail[1], head[1]], color="#1f5fbf", lw=2)
    ax.annotate("", xy=(sx + 0.15 * math.cos(sh), sy + 0.15 * math.sin(sh)), xytext=(sx, sy),
                arrowprops={"arrowstyle": "->", "color": "#1f5fbf", "lw": 2})
    ax.text(head[0] + 0.003, head[1] + 0.003, f"start: centre ({sx:.3f}, {sy:.3f}) m, heading "
            f"{math.degrees(sh):.1f} deg; head here", color="#1f5fbf", fontsize=8)
    for d, label in (((AXIS_M, 0.0), "x"), ((0.0, AXIS_M), "y")):
        ax.annotate("", xy=d, xytext=(0, 0), arrowprops={"arrowstyle": "->", "color": "#bf1f1f", "lw": 1.5})
        ax.text(d[0] + 0.005, d[1] + 0.005, label, color="#bf1f1f", fontsize=11)
    ax.text(0.003, -0.008, "origin (0, 0) of the mocap world", color="#bf1f1f", fontsize=8)
    bx, by = sheet.x0 + 0.015, sheet.y0 + 0.025
    ax.plot([bx, bx + SCALE_BAR_M], [by, by], color="black", lw=2)
    for k in range(int(round(SCALE_BAR_M * 10)) + 1):
        ax.plot([bx + 0.1 * k] * 2, [by - 0.004, by + 0.004], color="black", lw=1)
    ax.text(bx, by - 0.012, f"{SCALE_BAR_M * MM_PER_M:.0f} mm (ticks every 100 mm): measure it on the print; "
            f"arena {arena.name}, seed {arena.seed}, {arena.n_posts} posts of radius "
            f"{arena.post_radius_m * MM_PER_M:.1f} mm; print at 100 % (1:1)", fontsize=10)
    fig.savefig(path, format="pdf")
    plt.close(fig)
