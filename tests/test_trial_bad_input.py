"""Bad trial input (issue 23): integers checked as integers, a refused trial leaves the gait
generator as it was, and a trial whose node died ends with its own reason, not a second error."""

from __future__ import annotations

import pytest
import yaml

from oal_tracking.trials.runner import (
    GaitStateView,
    TrialError,
    TrialPlan,
    load_parameter_file,
    make_plan,
    run_trial,
)
from support.ros import get_remote_parameters, installed_executable, private_node, running, workspace_env


def _params(tmp_path, **values):
    f = tmp_path / "p.yaml"
    values = {"gait": "sparse_ellipse", **values}
    f.write_text(yaml.safe_dump({"gait_generator": {"ros__parameters": values}}))
    return f


def test_integers_are_checked_as_integers_and_values_by_the_generators_table(tmp_path):
    with pytest.raises(TrialError) as err:
        load_parameter_file(_params(tmp_path, cycles=3.5))
    f = tmp_path / "p.yaml"
    assert str(err.value) == f"{f}: gait_generator parameter cycles: need an integer, got 3.5"
    with pytest.raises(TrialError, match="period_s: need period_s > 0, got -1"):
        load_parameter_file(_params(tmp_path, period_s=-1))
    assert load_parameter_file(_params(tmp_path, cycles=3, period_s=4))["period_s"] == 4.0
    with pytest.raises(TrialError, match="gait_generator parameter period_s: need period_s > 0, got -1.0"):
        make_plan(tmp_path, gait="sparse_ellipse", overrides={"period_s": -1.0})
    with pytest.raises(TrialError, match="cycles must be an integer >= 1, got 3.5"):
        make_plan(tmp_path, gait="sparse_ellipse", cycles=3.5)


def test_oal_trial_refuses_a_bad_period_before_contacting_anything(tmp_path, capsys):
    # no gait generator runs: the refusal comes before any ROS call (else: "no gait_state ...")
    from oal_bringup.cli import main

    capsys.readouterr()
    code = main(["trial", "sparse_ellipse", "--period", "-1", "--output-dir", str(tmp_path / "bags")])
    err = capsys.readouterr().err
    assert code == 1
    assert err.strip().splitlines() == [
        "oal trial: error: gait_generator parameter period_s: need period_s > 0, got -1.0"
    ]
    assert not (tmp_path / "bags").exists()


@pytest.mark.ros
def test_a_refused_parameter_set_leaves_the_generator_as_it_was(tmp_path):
    """The node is asked (the runner's own check bypassed): all of a trial's values or none."""
    import rclpy

    from oal_tracking.trials.runner_node import RosStack

    pfile = tmp_path / "gait.yaml"
    pfile.write_text(yaml.safe_dump({"gait_generator": {"ros__parameters": {
        "gait": "sparse_ellipse", "period_s": 0.6, "ramp_s": 0.2, "rate_hz": 50.0,
        "allow_below_min_period": True}}}))  # plumbing at a short period, not the gait's physics
    cmd = [str(installed_executable("oal_gait", "gait_generator")), "--ros-args", "--params-file", str(pfile)]
    with running(cmd, env=workspace_env()):
        context = rclpy.Context()
        rclpy.init(context=context)
        stack = RosStack(context=context, expected_markers=8)
        try:
            assert stack.wait(lambda: stack.gait_state.updates > 0, 30.0)
            with pytest.raises(TrialError, match=r"rejected \['gait', 'period_s'\] \(none applied\)"):
                stack.set_gait_parameters({"gait": "travelling_wave", "period_s": -1.0})
            with private_node("check_params") as (node, executor):
                got = get_remote_parameters(node, "gait_generator", ["gait", "period_s"], executor)
                assert got == {"gait": "sparse_ellipse", "period_s": 0.6}
                stack.set_gait_parameters({"gait": "travelling_wave", "period_s": 0.8})  # a good set applies
                got = get_remote_parameters(node, "gait_generator", ["gait", "period_s"], executor)
                assert got == {"gait": "travelling_wave", "period_s": 0.8}
        finally:
            stack.close()
            rclpy.try_shutdown(context=context)


class _DeadStack:
    """The stack after the driver died and its launch stopped the gait generator with it."""

    def __init__(self, log: list[str]) -> None:
        self.gait_state = GaitStateView(state="idle", updates=1)
        self.logged = log
        self.stopped_recorder = False

    def wait(self, predicate, timeout_s):
        return bool(predicate())

    def set_gait_parameters(self, values):
        pass

    def start_gait(self):
        self.gait_state.update({"state": "running", "cycle": "0"})
        return "started"

    def stop_gait(self):
        raise TrialError("/gait_generator/stop not available within 10 s: is gait_generator running?")

    def start_recorder(self, output_dir, name, info, arena):
        (output_dir / name).mkdir(parents=True)
        return object()

    def stop_recorder(self, handle):
        self.stopped_recorder = True
        return 0

    def log(self, text):
        self.logged.append(text)

    def reset_world(self):  # a lab stack: no simulated world to reset
        return None

    def start_pose(self, newer_than):  # and no mocap pose before the trial
        return None

    def stream_problems(self, required, stale_s):
        if self.gait_state.state == "running":
            return ["driver: joint_states stopped 1.2 s ago (has ax12_driver died?)"]
        return []

    def recorder_problem(self, handle, stale_s):
        return None


def test_a_trial_whose_driver_died_ends_with_that_reason_once(tmp_path):
    log: list[str] = []
    stack = _DeadStack(log)
    plan = TrialPlan(gait="sparse_ellipse", parameters={}, output_dir=tmp_path, repeats=1, settle_s=0.0)
    with pytest.raises(TrialError) as err:
        run_trial(plan, stack, 1, ask=lambda _: None)
    why = "driver: joint_states stopped 1.2 s ago (has ax12_driver died?)"
    assert str(err.value) == f"trial 1/1 aborted: {why}"
    assert stack.stopped_recorder
    notes = [ln for ln in log if "could not be stopped" in ln]
    assert len(notes) == 1 and "the generator is gone too" in notes[0]
    assert not any(why in ln for ln in log)  # the reason is the raised error's alone: said once
