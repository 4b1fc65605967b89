"""The installed mocap_bridge executable against the simulator over loopback UDP (--params-file)."""

from __future__ import annotations

import math
import re
import signal
import threading
import time

import numpy as np
import pytest

from oal_tracking.midline_cloud import unpack_midline
from oal_tracking.natnet.sim import (
    Faults,
    NatNetServer,
    ScriptedSerpenoid,
    ServerConfig,
    free_udp_port,
    multicast_loopback_works,
)
from support.ros import installed_executable, private_node, running, spin_until, workspace_env

pytestmark = [pytest.mark.ros, pytest.mark.slow]


@pytest.fixture
def ros():
    with private_node("mocap_test_listener") as pair:
        yield pair


def _params_file(tmp_path, **params) -> str:
    lines = ["mocap_bridge:", "  ros__parameters:"]
    for k, v in params.items():
        lines.append(
            f"    {k}: {str(v).lower() if isinstance(v, bool) else repr(v) if isinstance(v, str) else v}"
        )
    path = tmp_path / "mocap.yaml"
    path.write_text("\n".join(lines) + "\n")
    return str(path)


def _run_bridge(
    ros,
    tmp_path,
    cfg: ServerConfig,
    want: int = 200,
    timeout: float = 25.0,
    stop_sig: int = signal.SIGINT,
    silent_check: bool = False,
    **extra,
):
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import PointCloud2

    node, ex = ros
    clouds, poses, diags = [], [], []
    qos = QoSProfile(depth=500, reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(PointCloud2, "mocap/midline", lambda m: clouds.append((m, time.time_ns())), qos)
    node.create_subscription(PoseStamped, "mocap/body_pose", poses.append, qos)
    server = NatNetServer(cfg, ScriptedSerpenoid()).start()
    hw = f"127.0.0.1:{server.command_port}"  # this bridge's status, not another's on the domain
    node.create_subscription(
        DiagnosticArray,
        "diagnostics",
        lambda d: diags.append(d) if any(s.hardware_id == hw for s in d.status) else None,
        50,
    )
    params = dict(
        command_port=server.command_port,
        multicast=cfg.multicast,
        data_port=cfg.data_port,
        diagnostics_period_s=0.2,
        **extra,
    )
    exe = installed_executable("oal_tracking", "mocap_bridge")
    try:
        with running(
            [str(exe), "--ros-args", "--params-file", _params_file(tmp_path, **params)], env=workspace_env()
        ) as proc:
            ok = spin_until(ex, lambda: len(clouds) >= want, timeout)
            assert ok, f"only {len(clouds)} clouds within {timeout} s"
            server.stop()
            # Let the bridge publish what it still holds, and one more diagnostics message.
            n_diag = len(diags)
            spin_until(ex, lambda: len(diags) >= n_diag + 3, 5.0)
            if silent_check:  # Motive gone quiet: "connected but no frames" is an error, not silence
                assert spin_until(ex, lambda: _level(diags[-1]) == 2, 5.0), _diag(diags[-1])
            proc.send_signal(stop_sig)
            out, _ = proc.communicate(timeout=10)
            assert proc.returncode == 0, out
            assert "Traceback" not in out, out
    finally:
        server.stop()
    return server, clouds, poses, diags


def _level(arr) -> int:
    lvl = next(s.level for s in arr.status if s.name == "mocap_bridge: natnet")
    return lvl[0] if isinstance(lvl, bytes) else int(lvl)  # rclpy maps the byte field to bytes


def _diag(arr) -> dict[str, str]:
    st = [s for s in arr.status if s.name == "mocap_bridge: natnet"]
    return {kv.key: kv.value for kv in st[0].values} if st else {}


def _check_against_sent(server, clouds, poses, labeled: bool = True):
    by_number = {s.frame_number: s for s in server.log}
    numbers, errors = [], []
    for msg, recv_ns in clouds:
        assert msg.header.frame_id == "world" and msg.width == 8 and msg.point_step == 28 and not msg.is_dense
        m = unpack_midline(msg)
        sent = by_number[m.frame_number]
        assert sent.sent
        assert np.array_equal(m.valid, sent.valid)
        np.testing.assert_allclose(m.positions[m.valid], sent.positions[sent.valid], atol=2e-6)
        assert np.all(np.isnan(m.positions[~m.valid]))
        if labeled:
            assert np.all(m.marker_id[m.valid] == (1 << 16) + 1 + np.flatnonzero(m.valid))
        # Stamp = mid-exposure on the ROS clock (true value: the send minus Motive's 4 ms latency),
        # estimated by a running minimum of one-way delays: never before the truth, never after receipt.
        stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        true_mid = sent.transmit_wall_ns - 4_000_000
        assert true_mid - 1_000_000 <= stamp <= recv_ns
        errors.append(stamp - true_mid)
        numbers.append(m.frame_number)
    assert np.median(errors) < 50e6
    assert numbers == sorted(numbers) and len(set(numbers)) == len(numbers)
    # No frame lost between the first and the last published, except those the server dropped.
    expected = [s.frame_number for s in server.log if s.sent and numbers[0] <= s.frame_number <= numbers[-1]]
    assert numbers == expected
    assert len(poses) >= len(clouds) - 5
    p = poses[-1]
    sent = by_number[numbers[-1]]
    np.testing.assert_allclose(
        [p.pose.position.x, p.pose.position.y, p.pose.position.z],
        np.nanmean(sent.positions[sent.valid], axis=0),
        atol=1e-5,
    )
    yaw = 2 * math.atan2(p.pose.orientation.z, p.pose.orientation.w)
    assert math.cos(yaw) > 0.9  # the scripted body faces +x
    return numbers


def test_installed_bridge_with_params_file_faults_and_diagnostics(ros, tmp_path):
    faults = Faults(drop_probability=0.03, occlude_probability=0.01, seed=5)
    cfg = ServerConfig(version="4.1", rate_hz=240, faults=faults)
    server, clouds, poses, diags = _run_bridge(ros, tmp_path, cfg, want=300, silent_check=True)
    numbers = _check_against_sent(server, clouds, poses)
    dropped_between = sum(1 for s in server.log if not s.sent and numbers[0] < s.frame_number < numbers[-1])
    assert dropped_between > 0
    d = _diag(diags[-1])
    assert d["connected"] == "true" and d["server"] == "Motive NatNet 4.1"
    assert int(d["dropped"]) >= dropped_between
    # Frames published before this subscriber was matched by discovery are not seen here.
    assert int(d["frames_published"]) == int(d["frames_received"]) >= len(clouds)
    assert int(d["malformed"]) == 0
    assert any(int(_diag(a).get("occluded_marker_frames_total", "0")) > 0 for a in diags)
    assert float(d["latency_motive_ms"]) == pytest.approx(4.0, abs=0.01)


@pytest.mark.parametrize("version", ["3.0", "3.1", "4.0"])
def test_installed_bridge_every_version(ros, tmp_path, version):
    server, clouds, poses, diags = _run_bridge(
        ros, tmp_path, ServerConfig(version=version, rate_hz=240), want=120
    )
    _check_against_sent(server, clouds, poses)


def test_installed_bridge_multicast(ros, tmp_path):
    ok, why = multicast_loopback_works()
    if not ok:
        pytest.fail(f"multicast on loopback does not work here: {why}")
    cfg = ServerConfig(version="4.1", rate_hz=240, multicast=True, data_port=free_udp_port())
    server, clouds, poses, diags = _run_bridge(ros, tmp_path, cfg, want=120, stop_sig=signal.SIGTERM)
    _check_against_sent(server, clouds, poses)


def test_installed_bridge_orders_unlabeled_markers(ros, tmp_path):
    cfg = ServerConfig(
        version="4.1", rate_hz=240, labels="unlabeled", faults=Faults(occlude_probability=0.01, seed=2)
    )
    server, clouds, poses, diags = _run_bridge(
        ros, tmp_path, cfg, want=150, marker_set="", initial_head_direction=[1.0, 0.0]
    )
    _check_against_sent(server, clouds, poses, labeled=False)
    # With no history, markers are ordered from a frame that shows all of them (chain_order), so
    # the frames the bridge gets before its first complete one stay unordered; the bridge starts on
    # whichever frame arrives first, which can be an occluded one. After that continuity keeps the
    # order: no more unordered frames than the longest run of sent frames missing a marker.
    runs, run = [0], 0
    for sent in (e for e in server.log if e.sent):
        run = run + 1 if not np.all(sent.valid) else 0
        runs.append(run)
    assert int(_diag(diags[-1])["unordered_frames"]) <= max(runs)
    assert max(runs) <= 3  # the seeded occlusions leave complete frames often


def test_bad_parameter_is_refused_with_a_reason(tmp_path):
    exe = installed_executable("oal_tracking", "mocap_bridge")
    import subprocess

    out = subprocess.run(
        [str(exe), "--ros-args", "--params-file", _params_file(tmp_path, order="sideways")],
        env=workspace_env(),
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert out.returncode == 2
    assert "order: 'sideways' is not one of head_to_tail|tail_to_head" in out.stderr + out.stdout


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_while_starting_exits_cleanly(sig):
    exe = installed_executable("oal_tracking", "mocap_bridge")
    with running([str(exe), "--ros-args", "-p", "command_port:=9"], env=workspace_env()) as proc:
        time.sleep(1.0)  # somewhere in the imports, the node construction or the first spin
        proc.send_signal(sig)
        out, _ = proc.communicate(timeout=15)
    assert proc.returncode == 0, out
    assert "Traceback" not in out, out


_LOG = re.compile(r"^\[(INFO|WARN|ERROR)\] \[(\d+\.\d+)\] \[mocap_bridge\]: (.*)$")


def _bridge_log(ros, tmp_path, warns: int, **params):
    """Run the installed bridge until it has logged ``warns`` WARN lines and reported ERROR (30 s at
    most: start-up on a loaded machine takes a while); its log lines [(level, ros time, text)] and
    its diagnostics (told apart by hardware_id, server address:command port, from any other bridge)."""
    from diagnostic_msgs.msg import DiagnosticArray

    node, ex = ros
    hw = f"127.0.0.1:{params['command_port']}"
    diags = []
    node.create_subscription(
        DiagnosticArray,
        "diagnostics",
        lambda d: (
            diags.append(d)
            if any(st.name == "mocap_bridge: natnet" and st.hardware_id == hw for st in d.status)
            else None
        ),
        50,
    )
    exe = installed_executable("oal_tracking", "mocap_bridge")
    out_lines: list[str] = []
    with running(
        [str(exe), "--ros-args", "--params-file", _params_file(tmp_path, **params)], env=workspace_env()
    ) as proc:
        reader = threading.Thread(
            target=lambda: out_lines.extend(iter(proc.stdout.readline, "")), daemon=True
        )
        reader.start()
        spin_until(
            ex,
            lambda: (
                sum(ln.startswith("[WARN]") for ln in list(out_lines)) >= warns
                and any(_level(d) == 2 for d in diags)
            ),
            30.0,
        )
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=10)
        reader.join(5.0)
    out = "".join(out_lines)
    assert proc.returncode == 0 and "Traceback" not in out, out
    lines = [(m.group(1), float(m.group(2)), m.group(3)) for m in map(_LOG.match, out.splitlines()) if m]
    return lines, diags


def _warnings_after_start(lines):
    start = next(t for lvl, t, text in lines if lvl == "INFO" and text.startswith("NatNet "))
    return [(t - start, text) for lvl, t, text in lines if lvl == "WARN"]


def test_installed_bridge_pointed_at_no_server_warns_within_3_s_and_reports_error(ros, tmp_path):
    port = free_udp_port()  # nothing listens there
    lines, diags = _bridge_log(
        ros, tmp_path, 3, command_port=port, diagnostics_period_s=0.5, warning_repeat_s=3.0
    )
    warns = _warnings_after_start(lines)
    assert warns and warns[0][0] <= 3.0, lines
    gaps = np.diff([t for t, _ in warns])
    assert len(gaps) >= 1 and np.all((gaps > 2.7) & (gaps < 3.6)), warns  # repeated at the low rate only
    text = warns[0][1]
    for needed in (
        "nothing received from NatNet server 127.0.0.1",
        f"127.0.0.1:{port}",
        "unicast",
        "Data Streaming pane",
        "Transmission Type is Unicast",
        f"Command Port {port}",
        "Data Port 1511",
    ):
        assert needed in text, (needed, text)
    errors = [d for d in diags if _level(d) == 2]
    assert errors, "no ERROR diagnostics"
    last = next(s for s in errors[-1].status if s.name == "mocap_bridge: natnet")
    assert last.message.startswith("nothing received from NatNet server 127.0.0.1")
    assert _diag(errors[-1])["problem"] == "no_data" and _diag(errors[-1])["datagrams_received"] == "0"


def test_installed_bridge_pointed_at_a_server_whose_frames_fail_to_decode(ros, tmp_path):
    from test_natnet_health import TaglessServer

    with TaglessServer() as server:
        lines, diags = _bridge_log(ros, tmp_path, 1, command_port=server.port, diagnostics_period_s=0.5)
    warns = _warnings_after_start(lines)
    assert warns and warns[0][0] <= 3.0, lines
    m = re.match(
        r"(\d+) of (\d+) datagrams from NatNet server 127.0.0.1 in the last [\d.]+ s did not decode "
        r"as frames; last reason: FRAMEOFDATA \(4\.1\): frame ends after the params",
        warns[0][1],
    )
    assert m and int(m.group(1)) > 10, warns[0][1]
    errors = [d for d in diags if _level(d) == 2]
    assert errors and _diag(errors[-1])["problem"] == "undecodable"
    assert int(_diag(errors[-1])["undecoded_since_last_frame"]) > 10
    assert "end-of-data tag" in _diag(errors[-1])["last_decode_error"]
    assert _diag(errors[-1])["frames_published"] == "0"
