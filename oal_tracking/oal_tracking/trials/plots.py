"""The analysis report: a markdown file with PNG plots (matplotlib, headless Agg backend).

Plots: each trial's trajectory over the arena with the posts (coloured by the
kind of contact they gave), performance vs gait parameter with error bars
(mean +- sample std over the trials of each gait, as the paper's figures), and
commanded vs achieved joint angles.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from oal_tracking.trials import metrics as M
from oal_tracking.trials.analysis import override_text

KIND_COLOURS = {M.BENEFICIAL: "tab:green", M.DETRIMENTAL: "tab:red", M.NEUTRAL: "tab:blue"}
METRIC_LABELS = {
    "displacement_per_cycle_bl": "displacement per cycle (BL)",
    "speed_bl_per_s": "speed (BL/s)",
    "contact_fraction": "contact fraction tau/T",
    "mean_attack_angle_rad": "attack angle (rad)",
}


class ReportError(RuntimeError):
    """The report cannot be written where asked; the message says why."""


def _pyplot() -> Any:
    # matplotlib at first use, so that the Agg backend is chosen before pyplot is imported
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)


def trajectory_figure(data: Any, res: M.TrialMetrics, arena: Any, body_length_m: float) -> Any:
    """The trajectory plot: posts/walls (touched posts coloured by kind), midline snapshots with the
    head marked, the centroid path from its start (marked, with the forward axis), the head's path.

    Every legend entry is something drawn (a post kind only if a post of that kind is drawn; the
    forward-axis arrow too), and the legend stands outside the axes, right of the data, so it
    hides nothing; the title is fitted to the figure's width.
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(9, 5), layout="constrained")
    w0, w1 = res.cycles[0].t_start, res.cycles[-1].t_end
    drawn_kinds: list[str] = []
    if arena is not None:
        touched: dict[int, str] = {}
        for c in res.contacts:  # the worst kind a post gave wins the colour
            prev = touched.get(c.post)
            if prev != M.DETRIMENTAL:
                touched[c.post] = c.kind if prev is None or c.kind == M.DETRIMENTAL else prev
        for k, (x, y) in enumerate(arena.posts):
            kind = touched.get(k, "untouched")
            ax.add_patch(
                plt.Circle((x, y), arena.post_radius_m, color=KIND_COLOURS.get(kind, "0.6"), zorder=3)
            )
            if kind not in drawn_kinds:
                drawn_kinds.append(kind)
        for i, seg in enumerate(arena.walls):
            ax.plot(seg[:, 0], seg[:, 1], color="k", lw=2, label="wall" if i == 0 else None)
    ml = data.midline
    if ml is not None:
        sel = np.flatnonzero((ml.t >= w0) & (ml.t <= w1))
        step = max(1, int(round(0.25 / max(np.median(np.diff(ml.t)) if ml.t.size > 1 else 1, 1e-6))))
        snaps = sel[::step]
        for j, i in enumerate(snaps):
            ax.plot(
                ml.points[i, :, 0],
                ml.points[i, :, 1],
                color="0.75",
                lw=1,
                zorder=1,
                label="midline every 0.25 s" if j == 0 else None,
            )
        if snaps.size:
            ax.plot(
                ml.points[sel, 0, 0],
                ml.points[sel, 0, 1],
                color="tab:purple",
                lw=1,
                zorder=2,
                label="head path",
            )
            ax.plot(
                ml.points[snaps, 0, 0],
                ml.points[snaps, 0, 1],
                "^",
                color="tab:purple",
                ms=4,
                zorder=2,
                label="head",
            )
            first = sel[0]
            ax.plot(
                ml.points[first, :, 0],
                ml.points[first, :, 1],
                color="k",
                lw=1.5,
                zorder=2,
                label="midline at start",
            )
    p = data.pose
    sel = (p.t >= w0) & (p.t <= w1)
    arrow = []
    if sel.any():
        ax.plot(p.xy[sel, 0], p.xy[sel, 1], color="tab:orange", lw=2, label="centroid", zorder=4)
        ax.plot(*p.xy[sel][0], "o", color="tab:orange", mec="k", ms=7, zorder=5, label="start")
        ax.annotate(
            "",
            xy=p.xy[sel][0] + 0.2 * body_length_m * res.forward_axis,
            xytext=p.xy[sel][0],
            arrowprops={"arrowstyle": "->", "color": "tab:orange"},
        )
        arrow = [  # the annotation has no legend entry of its own: a proxy of the same look
            plt.Line2D(
                [], [], color="tab:orange", marker="$\u2192$", ms=14, ls="",
                label="forward axis (0.2 BL from the start)",
            )
        ]
    # the controller's gait switches: where the body was when each took effect, labelled
    decisions = [d for d in getattr(data, "decisions", []) if p.t.size and p.t[0] <= d.t <= p.t[-1]]
    for j, d in enumerate(decisions):
        x, y = np.interp(d.t, p.t, p.xy[:, 0]), np.interp(d.t, p.t, p.xy[:, 1])
        ax.plot(x, y, "D", color="tab:red", mec="k", ms=6, zorder=6, label="gait switch" if j == 0 else None)
        ax.annotate(f"{d.gait}{' (rev)' if d.direction < 0 else ''}", (x, y), xytext=(4, 4 + 9 * (j % 3)),
                    textcoords="offset points", fontsize=6, color="tab:red", zorder=6)
    xs = np.concatenate([p.xy[sel, 0], ml.points[..., 0].ravel() if ml is not None else []])
    ys = np.concatenate([p.xy[sel, 1], ml.points[..., 1].ravel() if ml is not None else []])
    if np.isfinite(xs).any():
        m = 0.3 * body_length_m
        ax.set_xlim(np.nanmin(xs) - m, np.nanmax(xs) + m)
        ax.set_ylim(np.nanmin(ys) - m, np.nanmax(ys) + m)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    posts = [
        plt.Line2D(
            [],
            [],
            color=KIND_COLOURS.get(k, "0.6"),
            marker="o",
            ls="",
            label=f"{k} post" if k != "untouched" else "post, no contact",
        )
        for k in drawn_kinds
    ]
    ax.legend(  # right of the axes: constrained layout makes room for it
        handles=[*ax.get_legend_handles_labels()[0], *arrow, *posts],
        fontsize=8,
        loc="upper left",
        bbox_to_anchor=(1.02, 1.0),
        borderaxespad=0.0,
    )
    title = ax.set_title(
        f"{data.bag.name}\n{len(res.cycles)} cycles, {np.mean(res.displacement_per_cycle_bl):.3f} BL/cycle",
        fontsize=10,
    )
    fit_width(fig, title)
    return fig


def fit_width(fig: Any, text: Any, margin: float = 0.98, smallest: float = 5.0) -> None:
    """Shrink a title's font until it fits the figure's width (long bag names; a half point a step)."""
    while True:
        fig.canvas.draw()
        if text.get_window_extent().width <= margin * fig.bbox.width or text.get_fontsize() <= smallest:
            return
        text.set_fontsize(text.get_fontsize() - 0.5)


def plot_trajectory(path: Path, data: Any, res: M.TrialMetrics, arena: Any, body_length_m: float) -> Path:
    """:func:`trajectory_figure` saved as a PNG."""
    plt = _pyplot()
    fig = trajectory_figure(data, res, arena, body_length_m)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_parameter(path: Path, param: str, table: Sequence[dict[str, Any]]) -> Path:
    """Each summary metric vs a gait parameter, mean +- std with n, one panel per metric."""
    plt = _pyplot()
    metrics = [m for m in M.SUMMARY_METRICS if any(row[m]["n"] for row in table)]
    fig, axes = plt.subplots(len(metrics), 1, figsize=(6, 2.4 * len(metrics)), sharex=True, squeeze=False)
    x = np.array([row[param] for row in table], dtype=float)
    for ax, m in zip(axes[:, 0], metrics, strict=True):
        mean = np.array([np.nan if row[m]["mean"] is None else row[m]["mean"] for row in table])
        std = np.array([0.0 if row[m]["std"] is None else row[m]["std"] for row in table])
        ax.errorbar(x / math.pi, mean, yerr=std, fmt="o-", capsize=4)
        for xi, yi, row in zip(x, mean, table, strict=True):
            ax.annotate(
                f"n={row[m]['n']}", (xi / math.pi, yi), textcoords="offset points", xytext=(4, 4), fontsize=7
            )
        ax.set_ylabel(METRIC_LABELS.get(m, m), fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel(f"{param} / pi" if param in ("phi", "theta") else param)
    fig.suptitle(f"performance vs {param} (mean +- std over trials)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_gaits(path: Path, by_gait: dict[str, dict[str, Any]]) -> Path:
    """Displacement per cycle per gait (mean +- std), when no parameter varies across them."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 3.5))
    names = list(by_gait)
    st = [by_gait[g]["displacement_per_cycle_bl"] for g in names]
    ax.bar(names, [s["mean"] or 0.0 for s in st], yerr=[s["std"] or 0.0 for s in st], capsize=4)
    ax.set_ylabel("displacement per cycle (BL)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_joint_tracking(path: Path, data: Any) -> Path | None:
    """Commanded vs achieved angle of each yaw joint over the trial (:func:`joints_figure`)."""
    fig = joints_figure(data)
    if fig is None:
        return None
    fig.savefig(path, dpi=100)
    _pyplot().close(fig)
    return path


def joints_figure(data: Any) -> Any:
    """One panel per yaw joint; the legend above the panels (it covers no joint), the title fitted."""
    cmd, st = data.commands, data.states
    if cmd is None or st is None:
        return None
    plt = _pyplot()
    n = len(cmd.names)
    fig, axes = plt.subplots(
        n, 1, figsize=(7, 1.4 * n + 1.2), sharex=True, squeeze=False, layout="constrained"
    )
    for j, ax in enumerate(axes[:, 0]):
        ax.plot(cmd.t, cmd.q[:, j], color="k", lw=1, label="commanded")
        ax.plot(st.t, st.q[:, j], color="tab:orange", lw=1, ls="--", label="achieved")
        ax.set_ylabel(f"{cmd.names[j]}\n(rad)", fontsize=7)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time (s)")
    title = fig.suptitle(f"{data.bag.name}\ncommanded vs achieved joint angles", fontsize=10)
    # above the first panel, right-aligned: it covers none of joint_1's curves
    axes[0, 0].legend(fontsize=7, loc="lower right", bbox_to_anchor=(1.0, 1.02), ncols=2, borderaxespad=0.0)
    fit_width(fig, title)
    return fig


def _fmt(s: dict[str, Any] | None, digits: int = 3) -> str:
    if not s or s.get("mean") is None:
        return "-"
    std = "" if s.get("std") is None else f" +- {s['std']:.{digits}f}"
    return f"{s['mean']:.{digits}f}{std} (n={s['n']})"


def check_report_dir(report_dir: str | Path) -> Path:
    """The report folder, if it can take a report (new or empty); else ReportError. `oal analyze`
    asks before reading any bag, :func:`write_report` again before writing."""
    d = Path(report_dir)
    if d.exists() and (not d.is_dir() or any(d.iterdir())):
        raise ReportError(f"report directory {d} exists and is not empty; refusing to overwrite it")
    return d


def failure_text(f: dict[str, Any]) -> str:
    """A bag that could not be analysed, in one line: the error and the reason its trial recorded."""
    text = str(f["error"])
    if f.get("aborted"):
        text += f" (its trial.yaml records the trial as aborted: {f['aborted']})"
    return text


def write_report(
    report_dir: str | Path, result: dict[str, Any], kept: Sequence[tuple[Any, Any, Any]]
) -> Path:
    """Write ``report.md`` and its plots into ``report_dir`` (must be new or empty).

    Every bag given is in it: the trials analysed, and each bag that could not be, with why.
    """
    d = check_report_dir(report_dir)
    d.mkdir(parents=True, exist_ok=True)
    bl = float(result["body_length_m"])
    failed = result.get("failed", [])
    lines = [
        "# Trial analysis",
        "",
        f"{len(result['bags'])} trials analysed of {len(result['bags']) + len(failed)} bags"
        + (f" ({len(failed)} not analysed, listed under \"Bags not analysed\")" if failed else "")
        + f". Body length {bl:.3f} m.",
        "",
    ]
    pd = result["p_detrimental"]
    lines += [f"p_d (trials meeting a detrimental post): {'-' if pd is None else f'{pd:.3f}'}", ""]
    lines += [
        "## Per gait (mean +- std, n)",
        "",
        "| gait | trials | displacement/cycle (BL) | speed (BL/s) | tau/T | attack angle (rad) | p_d |",
        "|---|---|---|---|---|---|---|",
    ]
    for g, s in result["summary"]["by_gait"].items():
        p = "-" if s["p_detrimental"] is None else f"{s['p_detrimental']:.2f}"
        lines.append(
            f"| {g} | {s['trials']} | {_fmt(s['displacement_per_cycle_bl'])} | "
            f"{_fmt(s['speed_bl_per_s'])} | {_fmt(s['contact_fraction'])} | "
            f"{_fmt(s['mean_attack_angle_rad'])} | {p} |"
        )
    lines.append("")
    tables = result["summary"]["by_parameter"]
    if tables:
        lines += ["## Performance vs gait parameter", ""]
        for param, table in tables.items():
            png = plot_parameter(d / f"vs_{param}.png", param, table)
            lines += [f"![performance vs {param}]({png.name})", ""]
    elif len(result["summary"]["by_gait"]) > 0:
        png = plot_gaits(d / "gaits.png", result["summary"]["by_gait"])
        lines += ["## Gaits", "", f"![displacement per gait]({png.name})", ""]
    lines += [
        "## Trials",
        "",
        "| bag | gait | cycles | disp/cycle (BL) | speed (BL/s) | tau/T | contacts (b/d/n) |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in result["bags"]:
        cc = r["contact_counts"]
        counts = "-" if cc is None else f"{cc['beneficial']}/{cc['detrimental']}/{cc['neutral']}"
        tf = "-" if r["contact_fraction"] is None else f"{r['contact_fraction']:.3f}"
        lines.append(
            f"| {Path(r['bag']).name} | {r['gait']} | {r['cycles']} | "
            f"{r['displacement_per_cycle_bl']:.3f} | {r['speed_bl_per_s']:.4f} | {tf} | {counts} |"
        )
    lines.append("")
    if failed:
        lines += [
            "## Bags not analysed",
            "",
            "| bag | why it could not be analysed | recorded `aborted:` reason |",
            "|---|---|---|",
        ]
        for f in failed:
            cells = [str(f["bag"]), str(f["error"]), str(f.get("aborted") or "-")]
            lines.append("| " + " | ".join(c.replace("|", "\\|").replace("\n", " ") for c in cells) + " |")
        lines.append("")
    for (data, res, arena), r in zip(kept, result["bags"], strict=True):
        name = _safe(data.bag.name)
        lines += [f"### {data.bag.name}", ""]
        if r.get("arena_override"):
            lines.append(f"- arena: {override_text(r['arena_override'])}")
        for w in r["warnings"]:
            lines.append(f"- warning: {w}")
        png = plot_trajectory(d / f"{name}_trajectory.png", data, res, arena, bl)
        lines += [f"![trajectory]({png.name})", ""]
        jt = plot_joint_tracking(d / f"{name}_joints.png", data)
        if jt is not None:
            rms = r["joint_tracking_rms_rad"] or {}
            lines += [
                "joint tracking RMS (rad): "
                + ", ".join(f"{k} {v:.3f}" for k, v in rms.items() if v is not None),
                "",
                f"![joints]({jt.name})",
                "",
            ]
    lines += ["## Definitions", ""] + [f"- **{k}**: {v}" for k, v in result["definitions"].items()]
    out = d / "report.md"
    out.write_text("\n".join(lines) + "\n")
    return out
