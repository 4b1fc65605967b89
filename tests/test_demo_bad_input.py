"""Bad names given to `oal demo` and `oal mock-world` (issue 23): one line naming what is allowed,
no traceback, and no run folder left behind by a refused demo."""

from __future__ import annotations

import subprocess
import sys

import pytest

from oal_tracking.natnet.sim import free_udp_port

OAL = [sys.executable, "-m", "oal_bringup.cli"]


def _oal(*args: str, cwd) -> subprocess.CompletedProcess:
    return subprocess.run([*OAL, *args], capture_output=True, text=True, timeout=120, cwd=cwd)


def test_demo_refuses_an_unknown_name_in_one_line_and_leaves_no_run_folder(tmp_path):
    res = _oal("demo", "--arena", "dense_post", "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert res.returncode == 1
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("oal demo: failed: --arena: no arena 'dense_post'")
    assert "known arenas" in lines[0] and "Traceback" not in res.stderr + res.stdout
    assert not (tmp_path / "out").exists()
    from oal_bringup.demo import DemoConfig, DemoError, run_demo  # the same path, in this process

    with pytest.raises(DemoError, match=r"^--gait: unknown gait 'no_such_gait' in .*; known gaits: "):
        run_demo(DemoConfig(gait="no_such_gait", out_dir=tmp_path / "out"))
    with pytest.raises(DemoError, match=r"cycles must be an integer >= 1, got 3.5"):
        run_demo(DemoConfig(cycles=3.5, out_dir=tmp_path / "out"))  # type: ignore[arg-type]
    with pytest.raises(DemoError, match=r"batch_steps_per_cycle must be an integer >= 8, got 3$"):
        run_demo(DemoConfig(batch_steps_per_cycle=3, out_dir=tmp_path / "out"))
    assert not (tmp_path / "out").exists()


def test_mock_world_refuses_an_unknown_arena_in_one_line(tmp_path):
    res = _oal("mock-world", "--state-udp", str(free_udp_port()), "--arena", "dense_post", cwd=tmp_path)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("oal mock-world: error: --arena: no arena 'dense_post'")
    assert "Traceback" not in res.stderr
