"""Reports that hide nothing (issue 23): every bag not analysed listed with its reason and its
recorded `aborted:` reason, a folder of bags, the report folder checked first, an --arena
override stated and compared; plots whose legends cover no data (checked by bounding boxes)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from test_analysis_cli import BL, THR, oal_here, write_trial_bag

from oal_tracking.trials.runner import mark_sidecar

ABORT = "trial 2/6 aborted: driver: joint_states stopped 1.3 s ago (has ax12_driver died?)"


@pytest.fixture(scope="module")
def bags(tmp_path_factory) -> Path:
    """A folder of bags: two good ones (a post ahead) and one aborted early, without mocap."""
    d = tmp_path_factory.mktemp("bags")
    post_x = 0.1 + 0.2 * BL * 1.5 + THR
    for name in ("a_ahead", "b_ahead"):
        write_trial_bag(d / name, (post_x, 0.0), gait="ellipse_b", stop_x=post_x - THR + 0.002)
    write_trial_bag(d / "c_aborted", (post_x, 0.0), topics=["joint_states", "joint_commands"])
    mark_sidecar(d / "c_aborted", complete=False, aborted=ABORT)
    (d / "notes.txt").write_text("not a bag")  # a folder of bags may hold other files
    return d


def test_report_lists_each_bag_not_analysed_once_with_its_recorded_abort(bags, tmp_path, capsys):
    report = tmp_path / "report"
    res = oal_here(capsys, "analyze", str(bags / "a_ahead"), str(bags / "c_aborted"), "--report", str(report))
    assert res.returncode == 1
    text = (report / "report.md").read_text()
    assert "1 trials analysed of 2 bags (1 not analysed" in text
    section = text.split("## Bags not analysed", 1)[1].split("\n## ", 1)[0].split("\n###", 1)[0]
    (row,) = [ln for ln in section.splitlines() if str(bags / "c_aborted") in ln]
    assert "no messages on /mocap/body_pose" in row and ABORT in row
    # the failure's reason is printed once (stderr, with the recorded abort), stdout only counts it
    errors = [ln for ln in res.stderr.splitlines() if ln.startswith("oal analyze: error: ")]
    assert len(errors) == 1 and ABORT in errors[0]
    both = res.stdout + res.stderr
    assert both.count("no messages on /mocap/body_pose") == 1 and both.count(ABORT) == 1
    assert [ln for ln in res.stdout.splitlines() if "FAILED" in ln] == [
        "FAILED: 1 of 2 bags not analysed (c_aborted; each error above)"
    ]
    out = json.loads(oal_here(capsys, "analyze", str(bags / "c_aborted"), "--json").stdout)
    assert out["failed"][0]["aborted"] == ABORT and out["failed"][0]["complete"] is False


def test_a_folder_of_bags_is_its_bags_and_the_report_folder_is_checked_first(bags, tmp_path, capsys):
    res = oal_here(capsys, "analyze", str(bags), "--json")
    out = json.loads(res.stdout)
    assert [Path(b["bag"]).name for b in out["bags"]] == ["a_ahead", "b_ahead"]
    assert [Path(f["bag"]).name for f in out["failed"]] == ["c_aborted"]
    assert all("arena_override" not in b for b in out["bags"])  # no --arena: nothing overridden
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "old.md").write_text("an earlier report")
    res = oal_here(capsys, "analyze", str(bags), "--report", str(busy))
    assert res.returncode == 1 and "not empty; refusing to overwrite" in res.stderr
    assert "oal analyze: [" not in res.stderr  # refused before any bag was read
    assert [p.name for p in busy.iterdir()] == ["old.md"]


def test_arena_override_is_stated_and_compared_with_the_recorded_arena(bags, tmp_path, capsys):
    far = tmp_path / "far.yaml"
    posts = {"radius": 0.02, "centers": [[9, 9]]}
    far.write_text(yaml.safe_dump({"name": "far", "units": "m", "posts": posts}))
    res = oal_here(capsys, "analyze", str(bags / "a_ahead"), "--arena", str(far), "--json")
    (row,) = json.loads(res.stdout)["bags"]
    assert row["arena"] == "far" and row["contacts"] == []
    assert row["arena_override"] == {
        "given": "far", "recorded": "test_arena", "same_layout": False, "contacts": 0,
        "contacts_with_recorded": 1,
    }
    line = ("  arena: --arena far overrides the recorded arena test_arena, a different layout: "
            "0 contacts with far, 1 with the recorded test_arena")
    report = tmp_path / "report"
    text = oal_here(capsys, "analyze", str(bags / "a_ahead"), "--arena", str(far), "--report", str(report))
    assert text.stdout.splitlines().count(line) == 1
    assert line.strip() in (report / "report.md").read_text()
    # the recorded layout under another name: stated, the same layout
    post_x = 0.1 + 0.2 * BL * 1.5 + THR
    same = tmp_path / "same.yaml"
    same.write_text(yaml.safe_dump({"name": "copy", "units": "m",
                                    "posts": {"radius": 0.02, "centers": [[post_x, 0.0]]}}))
    res = oal_here(capsys, "analyze", str(bags / "a_ahead"), "--arena", str(same), "--json")
    row = json.loads(res.stdout)
    assert row["bags"][0]["arena_override"]["same_layout"] is True


# ------------------------------------------------------------------------------------ pictures

def _overlap(a, b) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


def _inside(inner, outer, tol: float = 1.0) -> bool:
    return (inner.x0 >= outer.x0 - tol and inner.x1 <= outer.x1 + tol
            and inner.y0 >= outer.y0 - tol and inner.y1 <= outer.y1 + tol)


def _data_points_px(ax) -> np.ndarray:
    """Every drawn data point of the axes in display pixels: line vertices and post circles' extents,
    those the axes show (clipped ones are not drawn)."""
    pts = [ax.transData.transform(np.column_stack([ln.get_xdata(), ln.get_ydata()]))
           for ln in ax.lines if len(ln.get_xdata())]
    for patch in ax.patches:
        e = patch.get_window_extent()
        pts.append(np.array([[e.x0, e.y0], [e.x1, e.y1], [e.x0, e.y1], [e.x1, e.y0]]))
    pts = np.concatenate(pts)
    box = ax.get_window_extent()
    shown = (pts[:, 0] >= box.x0) & (pts[:, 0] <= box.x1) & (pts[:, 1] >= box.y0) & (pts[:, 1] <= box.y1)
    return pts[shown]


def check_trajectory_figure(fig, min_points: int = 100):
    """No shown data point under the legend, the legend beside the axes, legend and title inside the
    figure; returns the axes."""
    fig.canvas.draw()
    ax = fig.axes[0]
    legend = ax.get_legend().get_window_extent()
    pts = _data_points_px(ax)
    assert pts.shape[0] > min_points
    inside = ((pts[:, 0] > legend.x0) & (pts[:, 0] < legend.x1)
              & (pts[:, 1] > legend.y0) & (pts[:, 1] < legend.y1))
    assert not inside.any(), f"{inside.sum()} data points under the legend"
    assert not _overlap(legend, ax.get_window_extent())  # beside the axes, not on them
    assert _inside(legend, fig.bbox) and _inside(ax.title.get_window_extent(), fig.bbox)
    return ax


def test_plots_legends_cover_no_data_and_titles_fit(bags, tmp_path):
    from oal_description.robot import load_robot
    from oal_tracking.trials.analysis import analyze_trial, load_trial, trial_arena
    from oal_tracking.trials.plots import _pyplot, joints_figure, trajectory_figure

    robot = load_robot()
    plt = _pyplot()
    long = tmp_path / "20261221_head_contact_left_ellipse_sparse_posts_12"  # a default bag name
    shutil.copytree(bags / "a_ahead", long)
    data = load_trial(long, robot)
    arena = trial_arena(data, None, robot)
    _, res = analyze_trial(data, robot, arena)
    fig = trajectory_figure(data, res, arena, robot.body_length_m)
    ax = check_trajectory_figure(fig)
    assert long.name in ax.title.get_text()
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "forward axis (0.2 BL from the start)" in labels and "detrimental post" in labels
    plt.close(fig)

    fig = joints_figure(data)
    fig.canvas.draw()
    legend = fig.axes[0].get_legend().get_window_extent()
    for a in fig.axes:  # above joint_1's panel: on no panel
        assert not _overlap(legend, a.get_window_extent())
    title = fig._suptitle.get_window_extent()
    assert _inside(legend, fig.bbox) and _inside(title, fig.bbox) and not _overlap(legend, title)
    plt.close(fig)
