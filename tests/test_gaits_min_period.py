"""A gait's measured min_period_s (issue 22): stored in the library, shown by `oal gaits show`,
enforced by the gait generator's settings, written back by `oal validity --write`."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from oal_bringup.cli import main as oal_main
from oal_gait.gaits.library import GaitLibraryError, load_library, parse_gait
from oal_gait.gaits.min_period import BelowMinPeriodError, check_period, default_period
from oal_gait.gaits.schedule import PARAMETERS, SettingsError, settings_from_parameters
from oal_sim.validity import Motion, Row, min_period, write_validity

ROOT = Path(__file__).resolve().parents[1]
BASE = {"name": "slow_wave", "description": "a travelling wave for the min period tests",
        "source": {"kind": "template", "detail": "test"}, "n_yaw_joints": 6, "fs": 0.5,
        "shape": {"template": {"family": "travelling_wave", "amplitude": 0.8}}}
VALIDITY = {"min_period_s": 8.0, "table": "config/gaits/validity.md", "command": "oal validity --write"}


def _gait(validity=VALIDITY):
    return parse_gait({**BASE, "validity": validity} if validity is not None else BASE, "test")


def test_the_library_reads_and_checks_the_validity_entry():
    assert _gait().min_period_s == 8.0 and _gait(None).min_period_s is None
    assert _gait({**VALIDITY, "min_period_s": None}).min_period_s is None
    with pytest.raises(GaitLibraryError, match="min_period_s: a period in s > 0"):
        _gait({**VALIDITY, "min_period_s": -1.0})
    with pytest.raises(GaitLibraryError, match="unknown key"):
        _gait({**VALIDITY, "periods": [2, 4]})


def test_a_period_below_the_minimum_is_refused_unless_allowed():
    g = _gait()
    assert check_period(g, 8.0) is None and check_period(g, 16.0) is None
    assert check_period(_gait(None), 0.5) is None  # nothing measured: nothing to refuse
    with pytest.raises(BelowMinPeriodError, match=r"period 4 s is below its min_period_s 8 s, .*validity.md"):
        check_period(g, 4.0)
    assert "allowed" in (check_period(g, 4.0, allow_below=True) or "")
    with pytest.raises(BelowMinPeriodError, match="no tested period"):
        check_period(_gait({**VALIDITY, "min_period_s": None}), 16.0)
    assert default_period(g)[0] == 8.0 and default_period(_gait(None))[0] == 4.0


class _Catalog:
    def __init__(self, gait):
        self.gait = gait

    def find_gait(self, name, gait_file=None):
        return self.gait


def test_the_gait_generator_settings_enforce_it():
    values = {**PARAMETERS.defaults(), "gait": "slow_wave", "period_s": 4.0}
    names, limits = [f"joint_{k}" for k in (1, 3, 5, 7, 9, 11)], [1.5708] * 6
    with pytest.raises(SettingsError, match="below its min_period_s 8 s"):
        settings_from_parameters(values, names, limits, _Catalog(_gait()))
    s = settings_from_parameters({**values, "allow_below_min_period": True}, names, limits, _Catalog(_gait()))
    assert s.period_warning and "below its min_period_s" in s.period_warning
    ok = settings_from_parameters({**values, "period_s": 8.0}, names, limits, _Catalog(_gait()))
    assert ok.period_warning is None


def _row(period, d_fwd, d_turn):
    q = Motion(0.1, 0.0, 0.2, 0.1)
    return Row("g", "--arena free", period, q, Motion(0.1 + d_fwd, 0.0, 0.2 + d_turn, 0.1))


def test_min_period_is_the_shortest_from_which_all_longer_agree():
    rows = [_row(2, 0.05, 0), _row(4, 0.0, 0.01), _row(8, 0.03, 0.0), _row(16, 0.0, 0.0)]
    assert min_period(rows) == 16  # 4 s agrees but 8 s does not: not from 4 s on
    assert min_period([_row(2, 0.0, 0.06), _row(4, 0.019, -0.049)]) == 4
    assert min_period([_row(16, 0.1, 0.0)]) is None


def test_write_validity_keeps_the_files_and_reads_back(tmp_path):
    files = [tmp_path / "paper.yaml", tmp_path / "optimized.yaml"]
    for f in files:
        shutil.copy(ROOT / "config" / "gaits" / f.name, f)
    gaits = [load_library(files[0]).get("travelling_wave"), load_library(files[1]).get("refined_link1_left")]
    before = [f.read_text() for f in files]
    write_validity(gaits, {"travelling_wave": 2.0, "refined_link1_left": None}, "t.md", "cmd")
    write_validity(gaits, {"travelling_wave": 4.0, "refined_link1_left": 16.0}, "t.md", "cmd")  # replaced
    assert load_library(files[0]).get("travelling_wave").min_period_s == 4.0
    assert load_library(files[1]).get("refined_link1_left").min_period_s == 16.0
    for f, old in zip(files, before, strict=True):
        new = f.read_text().splitlines()
        assert [line for line in new if "validity:" not in line] == [
            line for line in old.splitlines() if "validity:" not in line]  # comments and all else kept


def test_oal_gaits_show_json_carries_min_period(capsys):
    assert oal_main(["gaits", "show", "travelling_wave", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert "min_period_s" in out and "validity" in out


def _rows(gait, fwd_mujoco):
    q = Motion(0.3, 0.0, 0.1, 0.5)
    pairs = zip((2, 4, 8, 16), fwd_mujoco, strict=True)
    return [Row(gait, "--arena free", p, q, Motion(d, 0.0, 0.1, 0.5)) for p, d in pairs]


def test_merging_rows_replaces_those_gaits_only_and_names_their_command():
    from oal_sim.validity import merge, parse_table

    text = (ROOT / "config" / "gaits" / "validity.md").read_text()
    base = parse_table(text)
    new = _rows("arena_probe", (0.0, 0.3, 0.3, 0.3)) + _rows("travelling_wave", (0.0, 0.0, 0.3, 0.3))
    once = merge(text, new, "oal validity --write --gaits arena_probe travelling_wave")
    t = parse_table(once)
    assert t.command == base.command and t.notes == [*base.notes, (  # the committed notes stay
        ["arena_probe", "travelling_wave"], "oal validity --write --gaits arena_probe travelling_wave")]
    kept = [x for x in base.detail if "| travelling_wave |" not in x]
    assert [x for x in t.detail if "| travelling_wave |" not in x and "| arena_probe |" not in x] == kept
    tw = [i for i, x in enumerate(t.detail) if "| travelling_wave |" in x]
    assert tw == [i for i, x in enumerate(base.detail) if "| travelling_wave |" in x]  # in place
    assert t.detail[-4:] == [x for x in t.detail if "| arena_probe |" in x]  # a new gait: at the end
    assert "| travelling_wave | 8 |" in t.mins and t.mins[-1] == "| arena_probe | 4 |"
    twice = parse_table(merge(once, _rows("arena_probe", (0.3,) * 4), "cmd 2"))  # measured again
    assert twice.notes == [*base.notes, (["travelling_wave"], t.notes[-1][1]), (["arena_probe"], "cmd 2")]
    assert twice.mins[-1] == "| arena_probe | 2 |"
    with pytest.raises(ValueError, match="another agreement rule"):
        parse_table(text.replace("<= 0.02 BL", "<= 0.03 BL", 1))
    with pytest.raises(ValueError, match="3 blocks"):
        parse_table(text + "\nmore\n")


def test_oal_validity_write_gaits_merges_into_a_copy_of_the_config(tmp_path, monkeypatch, capsys):
    """`--write --gaits`: the table's other rows and the other gaits' text untouched, the named
    gaits' validity entries written with the command that measured them (the trials faked here)."""
    import oal_sim.validity as validity

    cfg = tmp_path / "config"
    shutil.copytree(ROOT / "config", cfg)
    monkeypatch.setenv("OAL_CONFIG_DIR", str(cfg))
    table = cfg / "gaits" / "validity.md"
    before = {f: f.read_text() for f in sorted((cfg / "gaits").glob("*"))}
    notes = validity.parse_table(before[table]).notes
    monkeypatch.setattr(validity, "measure", lambda g, p, e, robot=None: Motion(0.3, 0.0, 0.1, 0.5))
    assert oal_main(["validity", "--write", "--gaits", "arena_sparse", "refined_link1_left"]) == 0
    cmd = "oal validity --write --gaits arena_sparse refined_link1_left"
    t = validity.parse_table(table.read_text())
    earlier = [([g for g in gs if g != "arena_sparse"], c) for gs, c in notes]  # arena_sparse: measured again
    assert t.notes == [(gs, c) for gs, c in earlier if gs] + [(["arena_sparse", "refined_link1_left"], cmd)]
    assert "| arena_sparse | 2 |" in t.mins and "| refined_link1_left | 2 |" in t.mins
    lib = load_library(cfg / "gaits" / "optimized.yaml")
    assert lib.get("arena_sparse").validity == {"min_period_s": 2.0, "table": "config/gaits/validity.md",
                                                "command": cmd}
    assert lib.get("refined_link1_left").min_period_s == 2.0
    assert lib.get("refined_link2_left").min_period_s == 4.0  # another gait: as it was
    for f, old in before.items():
        if f != table:
            new = [x for x in f.read_text().splitlines() if "validity:" not in x]
            assert new == [x for x in old.splitlines() if "validity:" not in x]
            assert f.read_text().count("validity:") == old.count("validity:")  # replaced, none added
    with pytest.raises(SystemExit, match="names a gait twice"):
        oal_main(["validity", "--write", "--gaits", "arena_sparse", "arena_sparse"])
    with pytest.raises(SystemExit, match="drop --periods"):
        oal_main(["validity", "--write", "--periods", "4"])


def test_a_gait_designed_over_random_arenas_is_checked_on_its_first_test_seed():
    from oal_description.arena import load_arena
    from oal_gait.gaits.library import find_gait
    from oal_sim.study import seed_conditions
    from oal_sim.validity import design_scenario

    g = find_gait("arena_sparse")
    sc = design_scenario(g)
    a_seed, phase, _ = seed_conditions(g.evaluation["test_seeds"][0], True)
    assert (sc.post_at, sc.arena, sc.seed, sc.start_phase) == (None, "sparse_posts", a_seed, phase)
    assert sc.label == f"--arena sparse_posts --seed {a_seed} --start-phase {phase:.4f}"
    assert len(load_arena(sc.arena, seed=sc.seed).posts) > 0
    assert design_scenario(find_gait("arena_dense")).arena == "dense_posts"
    assert design_scenario(find_gait("travelling_wave")).label == "--arena free"
