"""Simulator -> client over real UDP on loopback: every version, unicast and multicast, all faults."""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest

from oal_tracking.bridge import BridgeConfig, MidlineExtractor
from oal_tracking.frames import motive_to_ros
from oal_tracking.natnet import codec as nn
from oal_tracking.natnet.client import ClientConfig, NatNetClient
from oal_tracking.natnet.sim import (
    CsvSource,
    Faults,
    NatNetServer,
    ScriptedSerpenoid,
    ServerConfig,
    free_udp_port,
    multicast_loopback_works,
    write_marker_csv,
)

MULTICAST_OK, MULTICAST_WHY = multicast_loopback_works()
ROBOT_S = ScriptedSerpenoid().marker_s


def stream(cfg: ServerConfig, source=None, seconds: float = 5.0, client_kw=None):
    source = source or ScriptedSerpenoid()
    server = NatNetServer(cfg, source).start()
    client = NatNetClient(ClientConfig(command_port=server.command_port, multicast=cfg.multicast,
                                       data_port=cfg.data_port, stale_s=0.1, **(client_kw or {})))
    client.start()
    got = []
    deadline = time.monotonic() + seconds
    try:
        while time.monotonic() < deadline:
            got += client.poll(0.02)
            if server.finished.is_set():
                got += client.poll(0.1)
                break
    finally:
        server.stop()
        client.close()
    return server, client, got


def compare(server, got, up_axis="y", mode="marker_set", exact_order=True):
    """Every received frame equals what was sent: frame number, positions (ROS), validity."""
    by_number = {(s.epoch, s.frame_number): s for s in server.log}
    ext = MidlineExtractor(BridgeConfig(tuple(ROBOT_S), marker_set="snake" if mode == "marker_set" else ""))
    epoch = 0
    for rf in got:
        if rf.restarted:
            epoch += 1
            ext.reset()
        sent = by_number[(epoch, rf.frame.frame_number)]
        assert sent.sent
        res = ext.extract(rf.frame)
        m = res.midline
        assert m.frame_number == sent.frame_number
        assert np.array_equal(m.valid, sent.valid), (sent.index, m.valid, sent.valid)
        np.testing.assert_allclose(m.positions[m.valid], sent.positions[sent.valid], atol=2e-6)
        # Independent of the bridge: the raw marker set converted by the stated convention.
        if mode == "marker_set":
            raw = rf.frame.marker_set("snake").positions.astype(float)
            conv = np.column_stack([raw[:, 0], -raw[:, 2], raw[:, 1]])
            ok = sent.valid[sent.stream_order]
            np.testing.assert_allclose(conv[ok], sent.positions[sent.stream_order][ok], atol=2e-6)
            np.testing.assert_allclose(motive_to_ros(raw), conv)
    return ext


@pytest.mark.parametrize("version", ["3.0", "3.1", "4.0", "4.1"])
def test_unicast_every_version_every_frame(version):
    cfg = ServerConfig(version=version, rate_hz=240, frames=180)
    server, client, got = stream(cfg)
    sent = [s for s in server.log if s.sent]
    numbers = [rf.frame.frame_number for rf in got]
    assert numbers == sorted(numbers) and len(set(numbers)) == len(numbers)
    # Every frame from the first one after the handshake arrives, in order, none invented.
    assert numbers == [s.frame_number for s in sent if s.frame_number >= numbers[0]]
    assert len(numbers) >= len(sent) // 2
    assert client.stats.dropped == 0 and client.stats.bad_packets == 0
    assert client.server_info.version == nn.Version.parse(version)
    assert client.model_definitions.marker_sets["snake"].marker_names == tuple(f"m{k}" for k in range(1, 9))
    assert server.commands_received.get(nn.NAT_KEEPALIVE, 0) >= 1
    compare(server, got)
    # Mid-exposure mapped onto the local clock: before arrival, by Motive's latency at least.
    for rf in got:
        assert rf.motive_latency_s == pytest.approx(0.004, abs=1e-6)
        assert rf.mid_exposure_ns <= rf.arrival_ns


@pytest.mark.parametrize("version", ["3.0", "4.1"])
def test_multicast(version):
    if not MULTICAST_OK:
        pytest.fail(f"multicast on loopback does not work on this machine: {MULTICAST_WHY}")
    port = free_udp_port()
    cfg = ServerConfig(version=version, rate_hz=240, frames=150, multicast=True, data_port=port)
    server, client, got = stream(cfg)
    sent = [s for s in server.log if s.sent]
    numbers = [rf.frame.frame_number for rf in got]
    assert numbers == [s.frame_number for s in sent if s.frame_number >= numbers[0]]
    assert len(numbers) >= len(sent) // 2 and client.stats.dropped == 0
    assert client.server_info.multicast
    assert server.commands_received.get(nn.NAT_KEEPALIVE, 0) == 0  # multicast: no keep-alive needed
    compare(server, got)


def test_dropped_frames_are_counted_from_frame_numbers():
    drops = frozenset({40, 41, 42, 90})
    server, client, got = stream(ServerConfig(rate_hz=240, frames=150, faults=Faults(drop_frames=drops)))
    assert client.stats.dropped == 4
    numbers = {rf.frame.frame_number for rf in got}
    dropped_numbers = {s.frame_number for s in server.log if not s.sent}
    assert len(dropped_numbers) == 4 and not numbers & dropped_numbers
    compare(server, got)


def test_occluded_markers_are_flagged_not_invented():
    faults = Faults(occlude={30: (0,), 31: (3, 4), 32: (7,)}, occlude_probability=0.02, seed=3)
    server, client, got = stream(ServerConfig(rate_hz=240, frames=120, faults=faults))
    ext = compare(server, got)
    assert ext is not None
    invalid = sum(int((~s.valid).sum()) for s in server.log if s.sent and s.frame_number in
                  {rf.frame.frame_number for rf in got})
    assert invalid >= 4
    f31 = next(rf for rf in got if rf.frame.frame_number == server.log[31].frame_number)
    lm = f31.frame.labeled_markers
    assert lm.occluded.tolist() == [False, False, False, True, True, False, False, False]


def test_swapped_markers_are_put_back_by_continuity():
    faults = Faults(swap={50: (2, 3), 51: (2, 3), 80: (0, 7)})
    server, client, got = stream(ServerConfig(rate_hz=240, frames=120, faults=faults))
    compare(server, got)  # the extracted midline equals the true (unswapped) one
    f50 = next(rf for rf in got if rf.frame.frame_number == server.log[50].frame_number)
    raw = f50.frame.marker_set("snake").positions
    s50 = server.log[50]
    # it was swapped on the wire
    np.testing.assert_allclose(motive_to_ros(raw[2]), s50.positions[3], atol=2e-6)


def test_unlabeled_markers_are_ordered_by_continuity():
    server, client, got = stream(
        ServerConfig(rate_hz=240, frames=120, labels="unlabeled", faults=Faults(occlude={60: (5,)}))
    )
    assert all(rf.frame.marker_set("snake") is None for rf in got)
    compare(server, got, mode="unlabeled")


def test_jitter_keeps_every_frame_in_order():
    server, client, got = stream(ServerConfig(rate_hz=240, frames=150, faults=Faults(jitter_s=0.002, seed=1)))
    numbers = [rf.frame.frame_number for rf in got]
    assert numbers == sorted(numbers) and client.stats.dropped == 0 and client.stats.late == 0
    compare(server, got)


@pytest.mark.parametrize("restart_clock", [True, False])
def test_server_restart_is_detected_and_the_client_reconnects(restart_clock):
    faults = Faults(restart_at=100, restart_pause_s=0.25, restart_frame_number=0, restart_clock=restart_clock)
    server, client, got = stream(ServerConfig(rate_hz=240, frames=220, faults=faults))
    assert client.stats.restarts == 1
    assert client.stats.handshakes >= 2
    assert sum(rf.restarted for rf in got) == 1
    after = [rf for rf in got if rf.frame.frame_number < 1000]
    assert len(after) >= 60  # the re-handshake brings the unicast stream back (120 frames follow the restart)
    assert client.stats.dropped == 0
    compare(server, got)
    # The clock mapping follows the new clock: mid-exposure stays just before arrival. A mapping
    # left on the old clock puts every frame after the restart ~0.7 s early (its elapsed time and
    # the pause); a loaded machine can stall the client a few hundred ms for a burst of frames
    # (seen: 0.35 s in CI), so the bound is on the median, and every frame stays within 1 s.
    lags = np.array([rf.arrival_ns - rf.mid_exposure_ns for rf in after])
    assert np.all(lags >= 0) and np.all(lags < 1e9)
    assert np.median(lags) < 0.2e9


def test_recorded_csv_source(tmp_path):
    src = ScriptedSerpenoid()
    times = [i / 120 for i in range(60)]
    pos = [src.markers(i, t)[0] for i, t in enumerate(times)]
    pos[10] = pos[10].copy()
    pos[10][2] = np.nan
    path = tmp_path / "markers.csv"
    write_marker_csv(path, times, pos)
    server, client, got = stream(ServerConfig(rate_hz=240, frames=60), source=CsvSource(path))
    compare(server, got)
    assert not server.log[10].valid[2]
    np.testing.assert_allclose(server.log[20].positions, pos[20], atol=1e-6)


def test_garbage_between_frames_is_counted_and_dropped():
    cfg = ServerConfig(rate_hz=240, frames=240)
    server = NatNetServer(cfg, ScriptedSerpenoid()).start()
    client = NatNetClient(ClientConfig(command_port=server.command_port, stale_s=0.1))
    client.start()
    spoof = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    got = []
    try:
        t0 = time.monotonic()
        sent_garbage = 0
        while time.monotonic() - t0 < 3.0 and not server.finished.is_set():
            got += client.poll(0.01)
            if client.connected and sent_garbage < 3:
                for pkt in (
                    b"\x07\x00\xff\x00abc",
                    b"\x07",
                    nn.encode_packet(nn.NAT_FRAMEOFDATA, b"\0" * 20) + b"x",
                ):
                    spoof.sendto(pkt, ("127.0.0.1", client.local_port))
                sent_garbage += 1
        got += client.poll(0.1)
    finally:
        spoof.close()
        server.stop()
        client.close()
    st = client.stats
    assert st.truncated == 6 and st.oversized == 3
    numbers = [rf.frame.frame_number for rf in got]
    assert numbers == [s.frame_number for s in server.log if s.sent and s.frame_number >= numbers[0]]
    compare(server, got)


def test_multicast_server_restart_is_followed():
    if not MULTICAST_OK:
        pytest.fail(f"multicast on loopback does not work on this machine: {MULTICAST_WHY}")
    faults = Faults(restart_at=80, restart_pause_s=0.2, restart_frame_number=5)
    cfg = ServerConfig(rate_hz=240, frames=200, multicast=True, data_port=free_udp_port(), faults=faults)
    server, client, got = stream(cfg)
    assert client.stats.restarts == 1 and client.stats.handshakes >= 2
    first_after = next(rf for rf in got if rf.restarted)
    assert first_after.frame.frame_number == 5  # multicast keeps flowing: no frame lost to the restart
    compare(server, got)
