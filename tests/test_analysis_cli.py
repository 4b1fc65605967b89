"""`oal analyze` on synthetic rosbag2 bags with known answers, and its handling of bad input."""

from __future__ import annotations

import hashlib
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from oal_tracking.midline_cloud import FIELDS, make_midline, pack_midline
from oal_tracking.trials.bagio import BagWriter, resolve_topics, typestore
from oal_tracking.trials.sidecar import new_sidecar, write_sidecar

ROOT = Path(__file__).resolve().parents[1]
OAL = [sys.executable, "-m", "oal_bringup.cli"]
BL = 0.72
MARKER_S = np.array([0.03, 0.12, 0.21, 0.30, 0.42, 0.51, 0.60, 0.69])
T = 2.0  # gait period
FPS = 120.0
EPOCH = 1_700_000_000 * 10**9
R = 0.02
THR = R + 0.025 + 0.005  # post radius + half width (config/robot.yaml) + default tolerance
YAW = ["joint_1", "joint_3", "joint_5", "joint_7", "joint_9", "joint_11"]


def _types():
    ts = typestore()
    return ts, ts.types


def _header(types, t: float, frame: str = "world"):
    ns = EPOCH + round(t * 1e9)
    return types["std_msgs/msg/Header"](stamp=types["builtin_interfaces/msg/Time"](
        sec=ns // 10**9, nanosec=ns % 10**9), frame_id=frame)


def write_trial_bag(bag: Path, post_xy: tuple[float, float] | None, gait: str = "ellipse_a",
                    params: dict | None = None, topics: list[str] | None = None, lag: float = 0.0,
                    stop_x: float = math.inf) -> None:
    """3 cycles from t = 1 s (T = 2 s); the straight body slides +x at 0.2 BL per cycle.

    The head stops at ``stop_x`` (held by a post); joint_states lag joint_commands by ``lag``.
    """
    ts, ty = _types()
    topics = topics or ["mocap/midline", "mocap/body_pose", "gait_state", "joint_commands", "joint_states"]
    w = BagWriter(bag, resolve_topics(topics), flush_period_s=1e9).open()
    v = 0.2 * BL / T
    have = {t.lstrip("/") for t in w.topics}
    for i, t in enumerate(np.arange(0.0, 8.5, 1.0 / FPS)):
        ns = EPOCH + round(t * 1e9)
        head_x = min(0.1 + v * min(max(t - 1.0, 0.0), 3 * T), stop_x)
        pos = np.column_stack([head_x - MARKER_S, np.zeros(8), np.full(8, 0.02)])
        if "mocap/midline" in have:
            ml = make_midline(pos, np.ones(8, bool), frame_number=i, marker_id=np.arange(8))
            msg = ty["sensor_msgs/msg/PointCloud2"](
                header=_header(ty, t), height=1, width=8,
                fields=[ty["sensor_msgs/msg/PointField"](name=f.name, offset=f.offset, datatype=f.datatype,
                                                         count=f.count) for f in FIELDS],
                is_bigendian=False, point_step=28, row_step=28 * 8,
                data=np.frombuffer(pack_midline(ml), dtype=np.uint8), is_dense=False)
            w.write("mocap/midline", ns, ts.serialize_cdr(msg, "sensor_msgs/msg/PointCloud2"))
        if "mocap/body_pose" in have:
            c = pos[:, :2].mean(axis=0)
            P = ty["geometry_msgs/msg/Pose"](
                position=ty["geometry_msgs/msg/Point"](x=c[0], y=c[1], z=0.02),
                orientation=ty["geometry_msgs/msg/Quaternion"](x=0, y=0, z=0, w=1),
            )
            w.write(
                "mocap/body_pose",
                ns,
                ts.serialize_cdr(
                    ty["geometry_msgs/msg/PoseStamped"](header=_header(ty, t), pose=P),
                    "geometry_msgs/msg/PoseStamped",
                ),
            )
        if i % 12 == 0 and "gait_state" in have:  # 10 Hz
            tau = (t - 1.0) / T
            running = 0 <= tau < 3
            state = "running" if running else ("ramp_in" if tau < 0 else "idle")
            kv = {
                "gait": gait,
                "cycle": str(int(min(max(math.floor(tau), 0), 2))),
                "phase": f"{(tau - math.floor(tau)) if running else 0.0:.9f}",
                "running": "true" if state != "idle" else "false",
                "period_s": repr(T),
                "state": state,
            }
            KV, DS = ty["diagnostic_msgs/msg/KeyValue"], ty["diagnostic_msgs/msg/DiagnosticStatus"]
            st = DS(
                level=0,
                name="gait_generator",
                message=state,
                hardware_id=gait,
                values=[KV(key=k, value=val) for k, val in kv.items()],
            )
            w.write(
                "gait_state",
                ns,
                ts.serialize_cdr(
                    ty["diagnostic_msgs/msg/DiagnosticArray"](header=_header(ty, t, ""), status=[st]),
                    "diagnostic_msgs/msg/DiagnosticArray",
                ),
            )
        if i % 12 == 6 and "joint_commands" in have:  # 10 Hz joint traffic is enough here
            q = 0.3 * np.sin(2 * math.pi * t / T + np.arange(6))
            qa = 0.3 * np.sin(2 * math.pi * (t - lag) / T + np.arange(6))
            JS = ty["sensor_msgs/msg/JointState"]
            for topic, vals in (("joint_commands", q), ("joint_states", qa)):
                w.write(
                    topic,
                    ns,
                    ts.serialize_cdr(
                        JS(
                            header=_header(ty, t, ""),
                            name=YAW,
                            position=vals,
                            velocity=np.zeros(6),
                            effort=np.zeros(0),
                        ),
                        "sensor_msgs/msg/JointState",
                    ),
                )
        if i % 120 == 0:
            w.flush()
    w.close()
    arena = None
    if post_xy is not None:
        arena = {
            "name": "test_arena",
            "source": "test",
            "layout": {
                "name": "test_arena",
                "units": "m",
                "posts": {"radius": R, "centers": [list(post_xy)]},
            },
        }
    write_sidecar(
        bag, new_sidecar(bag.name, EPOCH, info={"gait": gait, "gait_parameters": params or {}}, arena=arena)
    )


def oal(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([*OAL, *args], capture_output=True, text=True, cwd=cwd, timeout=120)


def oal_here(capsys, *args: str) -> subprocess.CompletedProcess:
    """The same `oal` command run in this process (faster; same parser and handler)."""
    from oal_bringup.cli import main

    capsys.readouterr()
    code = main(list(args))
    out = capsys.readouterr()
    return subprocess.CompletedProcess(list(args), code, out.out, out.err)


def digest(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("data")
    lateral = (0.1 + 0.2, THR - 0.01)  # beside the path: the head reaches it, the push is sideways
    write_trial_bag(d / "lateral", lateral, gait="ellipse_a", params={"phi": 0.0})
    post_x = 0.1 + 0.2 * BL * 1.5 + THR  # dead ahead, reached after 1.5 cycles, then blocks the head
    for name in ("ahead", "ahead2"):
        write_trial_bag(
            d / name,
            (post_x, 0.0),
            gait="ellipse_b",
            params={"phi": math.pi / 4},
            lag=0.1,
            stop_x=post_x - THR + 0.002,
        )
    return d


def test_analyze_json_known_answers_and_report(data_dir, tmp_path, capsys):
    before = digest(data_dir)
    res = oal(
        "analyze",
        str(data_dir / "lateral"),
        str(data_dir / "ahead"),
        str(data_dir / "ahead2"),
        "--json",
        "--trajectories",
        "--report",
        str(tmp_path / "report"),
        cwd=tmp_path,
    )
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    lat, ahead, ahead2 = out["bags"]
    for b in (lat,):
        assert b["cycles"] == 3
        assert b["displacement_per_cycle_bl"] == pytest.approx(0.2, abs=1e-6)
        np.testing.assert_allclose(b["displacement_each_cycle_bl"], [0.2] * 3, atol=1e-6)
        assert b["speed_bl_per_s"] == pytest.approx(0.2 / T, abs=1e-6)
        tr = b["trajectory"]  # 10 Hz over the cycles: the centroid slides along +x, heading 0
        assert tr["t_s"][0] == pytest.approx(1.0) and tr["t_s"][-1] == pytest.approx(7.0)
        centroid0 = 0.1 - MARKER_S.mean()
        np.testing.assert_allclose(
            tr["x_m"], centroid0 + 0.2 * BL / T * (np.array(tr["t_s"]) - 1.0), atol=2e-5
        )
        assert set(tr["y_m"]) == {0.0} and set(tr["heading_rad"]) == {0.0}
    # lateral post: touched once the head tip is within THR: x_head >= post_x - sqrt(THR^2 - d^2)
    e = math.sqrt(THR**2 - (THR - 0.01) ** 2)
    v = 0.2 * BL / T
    t_touch = 1.0 + (0.2 - e) / v
    frames = np.arange(0.0, 8.5, 1.0 / FPS)
    first = frames[frames >= t_touch][0]
    (c,) = lat["contacts"]
    assert c["t_start"] == pytest.approx(first, abs=1e-6)
    assert c["t_end"] == pytest.approx(frames[frames <= 7.0][-1], abs=1e-6)  # until the cycles end
    assert c["kind"] == "neutral"
    assert c["s_end_m"] == pytest.approx(0.1 + 3 * 0.2 * BL - 0.3, abs=1e-6) and c["link_end"] == 2
    assert lat["contact_fraction"] == pytest.approx(c["duration_s"] / T, abs=1e-9)
    assert lat["attack_angles_rad"] == [pytest.approx(0.0, abs=1e-9)]
    assert lat["met_detrimental"] is False
    # a post dead ahead, reached after 1.5 cycles: detrimental
    assert [k["kind"] for k in ahead["contacts"]] == ["detrimental"]
    assert ahead["contacts"][0]["push_along_motion"] == pytest.approx(-1.0, abs=1e-6)
    assert out["p_detrimental"] == pytest.approx(2 / 3)
    # joint tracking: a 0.1 s lag on 0.3 sin(2 pi t / T): RMS error 0.3 * 2 sin(pi * 0.1 / T) / sqrt(2)
    rms = ahead["joint_tracking_rms_rad"]
    assert set(rms) == set(YAW)
    assert rms["joint_1"] == pytest.approx(0.3 * 2 * math.sin(math.pi * 0.1 / T) / math.sqrt(2), rel=0.05)
    assert all(v == pytest.approx(0.0, abs=1e-12) for v in lat["joint_tracking_rms_rad"].values())
    # tables across trials and vs the parameter that varies (phi)
    by_gait = out["summary"]["by_gait"]
    assert by_gait["ellipse_b"]["displacement_per_cycle_bl"]["n"] == 2
    assert by_gait["ellipse_b"]["p_detrimental"] == 1.0 and by_gait["ellipse_a"]["p_detrimental"] == 0.0
    phi = out["summary"]["by_parameter"]["phi"]
    assert [row["gait"] for row in phi] == ["ellipse_a", "ellipse_b"]
    assert phi[1]["displacement_per_cycle_bl"]["std"] == pytest.approx(0.0, abs=1e-9)
    # the report and its plots exist; the data directory is untouched
    report = Path(out["report"])
    text = report.read_text()
    for png in ("vs_phi.png", "lateral_trajectory.png", "ahead_joints.png"):
        assert f"({png})" in text
        assert (report.parent / png).stat().st_size > 1000
    assert digest(data_dir) == before
    # a second run may not overwrite that report
    again = oal_here(capsys, "analyze", str(data_dir / "lateral"), "--report", str(tmp_path / "report"))
    assert again.returncode == 1 and "not empty; refusing to overwrite" in again.stderr
    assert report.read_text() == text


def test_analyze_arena_option_overrides_sidecar(data_dir, tmp_path, capsys):
    arena = tmp_path / "far.yaml"
    arena.write_text(
        yaml.safe_dump({"name": "far", "units": "m", "posts": {"radius": R, "centers": [[10.0, 10.0]]}})
    )
    res = oal_here(capsys, "analyze", str(data_dir / "ahead"), "--arena", str(arena), "--json")
    assert res.returncode == 0, res.stderr
    b = json.loads(res.stdout)["bags"][0]
    assert b["arena"] == "far" and b["contacts"] == [] and b["contact_fraction"] == 0.0
    assert b["met_detrimental"] is False


def test_bad_inputs_give_clear_errors(data_dir, tmp_path, capsys):
    before = digest(data_dir)
    not_bag = tmp_path / "notes.txt"
    not_bag.write_text("hello")
    empty_dir = tmp_path / "empty"
    empty_dir.mkdir()
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "metadata.yaml").write_text(
        yaml.safe_dump(
            {
                "rosbag2_bagfile_information": {
                    "version": 9,
                    "storage_identifier": "mcap",
                    "relative_file_paths": ["junk_0.mcap"],
                    "duration": {"nanoseconds": 1},
                    "starting_time": {"nanoseconds_since_epoch": 0},
                    "message_count": 1,
                    "topics_with_message_count": [],
                    "files": [],
                }
            }
        )
    )
    (junk / "junk_0.mcap").write_bytes(b"this is not mcap data at all")
    partial = tmp_path / "missing_topics"
    write_trial_bag(partial, None, topics=["joint_states", "joint_commands"])
    bad_arena = tmp_path / "bad_arena.yaml"
    bad_arena.write_text(
        yaml.safe_dump({"name": "bad", "units": "m", "posts": {"radius": -0.1, "centers": [[0, 0]]}})
    )
    cases = [
        ((str(not_bag),), f"{not_bag}: not a rosbag2 bag (a bag is a directory"),
        ((str(tmp_path / "nope"),), f"{tmp_path / 'nope'}: no such bag"),
        ((str(empty_dir),), f"{empty_dir}: not a rosbag2 bag: metadata.yaml missing"),
        (
            (str(junk),),
            f"{junk / 'junk_0.mcap'} (not an MCAP file: no MCAP magic at its start): not a readable",
        ),
        ((str(partial),), "bag has no messages on /mocap/body_pose, /gait_state"),
        ((str(data_dir / "lateral"), "--arena", str(bad_arena)), "bad_arena.yaml"),
    ]
    for args, needle in cases:
        res = oal_here(capsys, "analyze", *args)
        assert res.returncode == 1, (args, res.stdout, res.stderr)
        errors = [ln for ln in res.stderr.splitlines() if ln.startswith("oal analyze: error: ")]
        assert len(errors) == 1 and needle in errors[0], (needle, res.stderr)
        assert "Traceback" not in res.stderr
    assert (
        "radius" in oal_here(capsys, "analyze", str(data_dir / "lateral"), "--arena", str(bad_arena)).stderr
    )
    assert digest(data_dir) == before


def test_batch_goes_on_past_bad_bags_and_names_each_file(data_dir, tmp_path, capsys):
    import shutil

    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: 9}\n")
    cut = tmp_path / "cut"
    shutil.copytree(data_dir / "lateral", cut)
    last = sorted(cut.glob("*.mcap"), key=lambda f: int(f.stem.rsplit("_", 1)[1]))[-1]
    last.write_bytes(last.read_bytes()[:-200])  # a recorder killed while writing: a truncated MCAP
    work = tmp_path / "cwd"
    work.mkdir()
    res = oal(
        "analyze", str(data_dir / "lateral"), str(junk), str(cut), str(data_dir / "ahead"), "--json", cwd=work
    )
    assert res.returncode == 1, res.stderr
    out = json.loads(res.stdout)
    assert [Path(b["bag"]).name for b in out["bags"]] == ["lateral", "ahead"]  # the batch went on
    assert [f["bag"] for f in out["failed"]] == [str(junk), str(cut)]
    assert out["failed"][0]["error"].startswith(f"{junk}")
    assert f"{last} (truncated: " in out["failed"][1]["error"]  # names the MCAP file itself
    errors = [ln for ln in res.stderr.splitlines() if ln.startswith("oal analyze: error: ")]
    assert len(errors) == 2 and str(last) in errors[1]
    progress = [ln for ln in res.stderr.splitlines() if ln.startswith("oal analyze: [")]
    assert progress == [
        f"oal analyze: [{k}/4] {b}"
        for k, b in enumerate([data_dir / "lateral", junk, cut, data_dir / "ahead"], 1)
    ]
    assert list(work.iterdir()) == []  # --json without --report writes nothing
    assert "report" not in out and all("trajectory" not in b for b in out["bags"])
    assert len(res.stdout) < 12_000, len(res.stdout)  # compact: two trials' metrics, no trajectories
    text = oal_here(capsys, "analyze", str(junk), "--quiet")
    assert text.returncode == 1 and text.stderr.startswith("oal analyze: error: ") and "FAILED" in text.stdout


def test_trajectory_plot_marks_head_and_start_and_legend_lists_only_what_is_drawn(data_dir):
    from oal_description.robot import load_robot
    from oal_tracking.trials.analysis import analyze_trial, load_trial, trial_arena
    from oal_tracking.trials.plots import _pyplot, trajectory_figure

    robot = load_robot()
    plt = _pyplot()
    labels = {}
    for name, arena_file in (("lateral", None), ("ahead", None), ("lateral", "free")):
        data = load_trial(data_dir / name, robot)
        arena = trial_arena(data, arena_file, robot)
        _, res = analyze_trial(data, robot, arena)
        fig = trajectory_figure(data, res, arena, robot.body_length_m)
        ax = fig.axes[0]
        labels[(name, arena_file)] = [t.get_text() for t in ax.get_legend().get_texts()]
        starts = [ln for ln in ax.lines if ln.get_label() == "start"]
        assert len(starts) == 1 and starts[0].get_xdata()[0] == pytest.approx(
            data.pose.xy[data.pose.t >= 1.0][0, 0]
        )
        head = [ln for ln in ax.lines if ln.get_label() == "head"][0]
        assert head.get_xdata()[0] == pytest.approx(data.midline.points[data.midline.t >= 1.0][0, 0, 0])
        plt.close(fig)
    common = ["midline every 0.25 s", "head path", "head", "midline at start", "centroid", "start",
              "forward axis (0.2 BL from the start)"]  # the arrow drawn at the start has its entry
    assert labels[("lateral", None)] == [*common, "neutral post"]
    assert labels[("ahead", None)] == [*common, "detrimental post"]
    assert labels[("lateral", "free")] == common  # no posts drawn: no post entries
