"""The demo's default trial shows obstacle-aided locomotion: it touches posts and they help."""

from __future__ import annotations

import argparse

from oal_bringup.commands import demo as demo_command
from oal_bringup.demo import DemoConfig, free_ground_reference

#: The default trial in batch (`free_ground_reference(DemoConfig(), "sparse_posts")`) moves
#: +0.485 BL per cycle with 29 post contacts, the same gait on free ground +0.036: a gain of
#: 0.449 BL per cycle (the full stack, `oal demo`: gains +0.406 to +0.509, tests/test_demo_e2e.py).
#: The test asks for two thirds of it.
GAIN_BL_PER_CYCLE = 0.3


def test_the_default_demo_trial_gains_from_the_posts() -> None:
    cfg = DemoConfig()  # the gait, arena, seed, period, ramp and cycles `make demo` runs
    among_posts = free_ground_reference(cfg, arena=cfg.arena)
    free = free_ground_reference(cfg)
    assert among_posts["post_contacts"] >= 10 and free["post_contacts"] == 0
    free_bl = free["mean_displacement_per_cycle_bl"]
    assert among_posts["mean_displacement_per_cycle_bl"] > free_bl + GAIN_BL_PER_CYCLE
    # every cycle goes forward, not one lucky push (the least one: +0.425 BL)
    assert min(among_posts["displacement_per_cycle_bl"]) > free_bl + 0.1


def test_oal_demo_defaults_are_the_demo_config() -> None:
    parser = argparse.ArgumentParser()
    demo_command.register(parser.add_subparsers())
    args = parser.parse_args(["demo"])
    cfg = DemoConfig()
    assert (args.gait, args.arena, args.cycles, args.period, args.seed) == (
        cfg.gait, cfg.arena, cfg.cycles, cfg.period_s, cfg.seed)
    # --ramp unset: the command gives the config's 1 s (half the period with --controller)
    assert args.ramp is None and cfg.ramp_s == 1.0
    # the batch run beside the ROS one: the same converged step in the command and the config
    assert args.batch_steps_per_cycle == cfg.batch_steps_per_cycle == 400
