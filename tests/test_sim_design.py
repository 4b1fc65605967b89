"""Arena-distribution gait design (oal_sim/design.py): a seeded run reproduces, candidates stay
within the joint limits, seeds are kept apart, and a design with no feasible gait is one clear error."""

from __future__ import annotations

import numpy as np
import pytest

from oal_description.cluster import Runner
from oal_gait.gaits.library import parse_gait
from oal_sim import design as ds
from oal_sim.study import Settings

TINY = Settings(cycles=1, steps_per_cycle=12, jobs=1, progress=False)
SMALL = ds.DesignSettings(generations=1, popsize=2, design_seeds=(1000,), trial=TINY)
HERE = Runner(None, 1, "this process")


def test_a_seeded_design_run_reproduces() -> None:
    a = ds.design(SMALL, HERE, progress=False)
    b = ds.design(SMALL, HERE, progress=False)
    assert np.array_equal(a.table, b.table) and a.history == b.history
    assert a.evaluations == 1 + SMALL.popsize and a.trials == a.evaluations * len(SMALL.design_seeds)
    # the design is the best candidate seen, the start gait's own fit among them
    assert a.start_mean_bl is not None and a.design_mean_bl >= a.start_mean_bl
    peak = parse_gait(ds.library_entry("arena_sparse", a, _fake_test(), "cmd"), "t").evaluator()
    assert float(np.max(peak.max_abs_joint_angles())) <= ds.joint_limit() + 1e-12


def _fake_test() -> dict[str, object]:
    return {"arena": "sparse_posts", "test_seeds": [0, 1], "mean_bl": 0.1, "sd_bl": 0.0, "ci95": [0.1, 0.1],
            "jams": 0, "resamples": 100, "against": {}, "beats_all": True}


def test_candidates_are_scaled_into_the_joint_limits() -> None:
    x = ds.start_vector("travelling_wave", 3) * 5.0  # far beyond the limits
    table = ds.candidate_table(x, 3, ds.joint_limit())
    ev = ds.gait_from_table("probe", table).evaluator()
    assert float(np.max(ev.max_abs_joint_angles())) <= ds.joint_limit()
    assert np.array_equal(table[0], table[-1])


def test_a_design_with_no_feasible_gait_is_one_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    def jammed(spec, settings, evaluator=None):  # type: ignore[no-untyped-def]
        return {"error": "the body is jammed"}

    monkeypatch.setattr(ds, "run_trial", jammed)
    with pytest.raises(ds.DesignError, match="no feasible gait: all 3 candidates jammed or failed"):
        ds.design(SMALL, HERE, progress=False)


def test_design_and_test_seeds_are_kept_apart() -> None:
    with pytest.raises(ds.DesignError, match="design seeds must be"):
        ds.design(ds.DesignSettings(design_seeds=(3,), trial=TINY), HERE)
    with pytest.raises(ds.DesignError, match="not a random arena type"):
        ds.design(ds.DesignSettings(arena="free", trial=TINY), HERE)
    with pytest.raises(ds.DesignError, match="test seeds must be"):
        ds.test("x", np.zeros((5, 2)), "sparse_posts", [1000, 1001], [], TINY, HERE)
    with pytest.raises(ds.DesignError, match="unknown library gait"):
        ds.test("x", np.zeros((5, 2)), "sparse_posts", [0, 1], ["nope"], TINY, HERE)


def test_a_test_reuses_the_per_seed_values_of_an_earlier_one_only_when_they_apply(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    table = ds.candidate_table(ds.start_vector("travelling_wave", 3), 3, ds.joint_limit())
    first = ds.test("x", table, "sparse_posts", [0, 1], ["sparse_ellipse"], TINY, HERE, resamples=100)
    known = ds.reusable(first, "sparse_posts", TINY)
    assert set(known) == {"sparse_ellipse"}
    ran: list[str] = []
    real = ds.run_trial

    def counted(spec, settings, evaluator=None):  # type: ignore[no-untyped-def]
        ran.append(spec.gait)
        return real(spec, settings, evaluator)

    monkeypatch.setattr(ds, "run_trial", counted)
    again = ds.test("x", table, "sparse_posts", [0, 1], ["sparse_ellipse"], TINY, HERE, resamples=100,
                    known=known)
    assert ran == ["x", "x"] and again["reused"] == ["sparse_ellipse"]
    same = [k for k in first if k != "reused"]
    assert {k: again[k] for k in same} == {k: first[k] for k in same}
    with pytest.raises(ds.DesignError, match="nothing to reuse"):
        ds.reusable(first, "sparse_posts", Settings(cycles=2, steps_per_cycle=12, jobs=1, progress=False))
    first["digests"]["sparse_ellipse"] = "changed"  # another definition of the gait: run again
    assert ds.reusable(first, "sparse_posts", TINY) == {}


def test_writing_an_entry_keeps_every_other_gaits_text(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """`--write` replaces or appends the entry's own lines only (the library export once re-wrapped
    the one-line validity entries that `oal validity --write` replaces)."""
    import yaml

    from oal_description.configdir import config_dir
    from oal_gait.gaits.library import load_library

    source = config_dir() / "gaits" / "optimized.yaml"
    file = tmp_path / "optimized.yaml"
    file.write_text(source.read_text())
    entry = {**next(g for g in yaml.safe_load(source.read_text())["gaits"] if g["name"] == "arena_dense"),
             "name": "arena_probe"}
    ds.write_entry(file, entry)
    assert file.read_text().startswith(source.read_text())
    ds.write_entry(file, {**entry, "description": "again"})  # the same name: replaced where it is
    ds.write_entry(file, {**entry, "name": "arena_dense", "description": "moved?"})
    text = file.read_text()
    assert text.count("- name: arena_probe") == 1 and text.count("- name: arena_dense") == 1
    lib = load_library(file)
    names = [g.name for g in lib.gaits]
    assert names[-1] == "arena_probe" and names.index("arena_dense") < names.index("arena_probe")
    assert lib.get("arena_dense").description == "moved?"
    before = source.read_text().split("- name: arena_dense")[0]
    assert text.startswith(before) and "validity: {min_period_s: 16.0" in before


def test_against_all_is_every_library_gait_but_the_one_designed() -> None:
    from oal_gait.gaits.library import load_gaits
    from oal_sim.commands.design import against_gaits

    got = against_gaits("all", "arena_sparse", False)
    assert "arena_dense" in got and "arena_sparse" not in got and len(got) == len(load_gaits()) - 1
    assert against_gaits("a, b", "arena_sparse", False) == ["a", "b"]
    assert against_gaits(None, "arena_dense", True) == ["travelling_wave"]
