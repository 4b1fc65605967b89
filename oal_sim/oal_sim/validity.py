"""Quasi-static validity, measured (issue 22): the gait period from which MuJoCo agrees with quasi-static.

For each gait in its design scenario (a gait designed against one post, i.e. with ``i0`` and
``side`` in its prediction: that post at its contact phase, one cycle from rest in the gait's
shape, as `oal sim --post-at I0:SIDE`; the head-contact ellipse templates (``head_contact_SIDE_*``
without a prediction): config/arenas/single_post.yaml, placed for them, mirrored for the right
side; a gait designed over random arenas (an ``evaluation`` in sparse_posts or dense_posts, oal
design): that arena at its first test seed, the study's layout and start phase of that seed; any
other gait: free ground; arenas with a half-period ramp and ``ARENA_CYCLES`` cycles), both engines
run the gait at each period; displacement (forward, in the
start heading, BL) and turn (rad) per cycle are compared. A period *agrees* when both differ by at
most ``TOL_FORWARD_BL`` and ``TOL_TURN_RAD``; the gait's ``min_period_s`` is the shortest tested
period from which every longer tested period agrees (None if the longest does not).
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import yaml

from oal_description.robot import Robot, load_robot
from oal_gait.gaits.library import Gait
from oal_sim.cluster import map_ordered
from oal_sim.engines import ENGINES, run_trial
from oal_sim.world import ShapeDrive

PERIODS_S = (2.0, 4.0, 8.0, 16.0)
TOL_FORWARD_BL = 0.02
TOL_TURN_RAD = 0.05
ARENA_CYCLES = 2
#: record steps per cycle in both engines (the quasi-static figures move < 1e-4 BL from 100 to 400)
STEPS_PER_CYCLE = 100


@dataclass(frozen=True)
class Scenario:
    """Where a gait is checked: ``post_at`` "I0:SIDE" (one post, from rest, 1 cycle) or an arena
    (ramp, ARENA_CYCLES cycles), ``mirror`` = the arena reflected in the start axis; ``seed`` = the
    random arena's seed and ``start_phase`` the phase the gait starts in (a study seed's)."""

    post_at: str | None
    arena: str = "free"
    mirror: bool = False
    seed: int | None = None
    start_phase: float = 0.0

    @property
    def label(self) -> str:
        if self.post_at:
            return f"--post-at {self.post_at}"
        if self.seed is not None:
            return f"--arena {self.arena} --seed {self.seed} --start-phase {self.start_phase:.4f}"
        return f"--arena {self.arena}" + (" (mirrored)" if self.mirror else "")

    @property
    def cycles(self) -> int:
        return 1 if self.post_at else ARENA_CYCLES


def design_scenario(gait: Gait) -> Scenario:
    """The gait's design scenario: its post if it was designed against one, the first test seed of
    its arena type if it was designed over random arenas, else free ground."""
    p = gait.prediction or {}
    if p.get("i0") is not None and p.get("side") is not None:
        return Scenario(f"{int(p['i0'])}:{p['side']}")
    if gait.evaluation is not None:
        from oal_sim.design import ARENAS
        from oal_sim.study import seed_conditions

        arena, k = gait.evaluation["arena"], int(gait.evaluation["test_seeds"][0])
        if arena not in ARENAS:
            raise ValueError(
                f"gait {gait.name!r}: evaluated in arena {arena!r}, for which validity has no scenario "
                f"(allowed: the random arena types {', '.join(ARENAS)})"
            )
        a_seed, phase, _ = seed_conditions(k, True)
        return Scenario(None, arena, seed=a_seed, start_phase=phase)
    for side in ("left", "right"):
        if gait.name.startswith(f"head_contact_{side}_"):
            return Scenario(None, "single_post", side == "right")
    return Scenario(None)


@dataclass(frozen=True)
class Motion:
    """Mean motion per cycle of one trial: forward and lateral (BL, start heading), turn (rad)."""

    forward_bl: float
    lateral_bl: float
    turn_rad: float
    max_torque_nm: float


def measure(gait: Gait, period_s: float, engine: str, robot: Robot | None = None) -> Motion:
    """One trial of the gait in its design scenario on an engine."""
    robot = robot or load_robot()
    sc = design_scenario(gait)
    ev = gait.evaluator()
    if sc.post_at is not None:
        from oal_sim.post_at import contact_phase, parse_post_at, post_at_arena

        post = parse_post_at(sc.post_at, len(robot.yaw_joints) + 1)
        phase = contact_phase(post, gait.prediction)
        arena = post_at_arena(robot, post, ev.joint_angles(phase))
        drive = ShapeDrive(ev, period_s, 1.0, 0.0)
    else:
        from dataclasses import replace

        from oal_description.arena import load_arena
        from oal_sim.study import PhaseShifted

        phase, arena = 0.0, load_arena(sc.arena, robot, seed=sc.seed)
        # the study's way to start at a phase: the gait itself is shifted, the ramp leads into it
        played: object = PhaseShifted(ev, sc.start_phase) if sc.start_phase else ev
        if sc.mirror:
            flip = np.array([1.0, -1.0])
            arena = replace(
                arena, name=arena.name + "_mirrored", posts=arena.posts * flip, walls=arena.walls * flip
            )
        drive = ShapeDrive(played, period_s, 1.0, 0.5 * period_s)
    rec = run_trial(
        engine,
        robot,
        arena,
        drive,
        sc.cycles,
        steps_per_cycle=STEPS_PER_CYCLE,
        start_phase=phase,
        exact_clearance=False,
    )
    d = rec.displacement_per_cycle().mean(axis=0)
    bl = robot.body_length_m
    tq = rec.joint_torque
    return Motion(
        float(d[0] / bl),
        float(d[1] / bl),
        float(d[2]),
        float(np.abs(tq).max()) if tq is not None and tq.size else 0.0,
    )


@dataclass(frozen=True)
class Row:
    """Both engines' motion of one gait at one period and whether they agree."""

    gait: str
    scenario: str
    period_s: float
    quasistatic: Motion
    mujoco: Motion

    @property
    def d_forward_bl(self) -> float:
        return self.mujoco.forward_bl - self.quasistatic.forward_bl

    @property
    def d_turn_rad(self) -> float:
        return self.mujoco.turn_rad - self.quasistatic.turn_rad

    @property
    def agrees(self) -> bool:
        return abs(self.d_forward_bl) <= TOL_FORWARD_BL and abs(self.d_turn_rad) <= TOL_TURN_RAD

    def to_dict(self) -> dict[str, object]:
        return {
            "gait": self.gait,
            "scenario": self.scenario,
            "period_s": self.period_s,
            "quasistatic": asdict(self.quasistatic),
            "mujoco": asdict(self.mujoco),
            "d_forward_bl": self.d_forward_bl,
            "d_turn_rad": self.d_turn_rad,
            "agrees": self.agrees,
        }


def _task(item: tuple[Gait, float, str]) -> Motion:
    gait, period, engine = item
    return measure(gait, period, engine)


def validity_rows(gaits: Sequence[Gait], periods: Sequence[float] = PERIODS_S, jobs: int = 1) -> list[Row]:
    """Both engines for every gait and period (one task per trial, spread over ``jobs`` processes)."""
    for p in periods:
        if not (math.isfinite(p) and p > 0):
            raise ValueError(f"periods must be finite and > 0 s, got {p}")
    items = [(g, float(p), e) for g in gaits for p in periods for e in ENGINES]
    motions = map_ordered(_task, items, workers=jobs, label="validity")
    rows = []
    for i in range(0, len(items), len(ENGINES)):
        g, p, _ = items[i]
        rows.append(Row(g.name, design_scenario(g).label, p, motions[i], motions[i + 1]))
    return rows


def min_period(rows: Sequence[Row]) -> float | None:
    """The shortest period from which every longer tested period agrees (rows of one gait)."""
    best: float | None = None
    for row in sorted(rows, key=lambda r: -r.period_s):
        if not row.agrees:
            break
        best = row.period_s
    return best


DETAIL_HEADER = (
    "| gait | scenario | period (s) | forward QS (BL) | forward MuJoCo (BL) | turn QS (rad) | "
    "turn MuJoCo (rad) | MuJoCo peak torque (N m) | agrees |",
    "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | --- |",
)
MIN_HEADER = ("| gait | min_period_s |", "| --- | ---: |")
_HEADER = re.compile(r"^Quasi-static validity \(issue 22\): `(?P<command>[^`]+)`\. (?P<rule>Agreement: .*)$")
_NOTE = re.compile(r"^Rows of (?P<gaits>[^:]+): `(?P<command>[^`]+)` \(merged into this table\)\.$")


def _rule() -> str:
    return (
        f"Agreement: |forward difference| <= {TOL_FORWARD_BL} BL and |turn difference| <= {TOL_TURN_RAD} "
        "rad per cycle; min period = the shortest tested period from which every longer one agrees."
    )


def _detail_lines(rows: Sequence[Row]) -> list[str]:
    out = []
    for r in rows:
        q, m = r.quasistatic, r.mujoco
        out.append(
            f"| {r.gait} | `{r.scenario}` | {r.period_s:g} | {q.forward_bl:+.4f} | {m.forward_bl:+.4f} | "
            f"{q.turn_rad:+.3f} | {m.turn_rad:+.3f} | {m.max_torque_nm:.2f} | {'yes' if r.agrees else 'no'} |"
        )
    return out


def _min_lines(rows: Sequence[Row]) -> list[str]:
    out = []
    for name in dict.fromkeys(r.gait for r in rows):
        mp = min_period([r for r in rows if r.gait == name])
        out.append(f"| {name} | {'none tested' if mp is None else f'{mp:g}'} |")
    return out


def markdown(rows: Sequence[Row], command: str) -> str:
    """The table: one line per gait and period, both engines' figures and the decision."""
    lines = [f"Quasi-static validity (issue 22): `{command}`. {_rule()}", "", *DETAIL_HEADER,
             *_detail_lines(rows), "", *MIN_HEADER, *_min_lines(rows)]
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class Table:
    """A committed validity table (`markdown`'s layout, with the notes of merged commands), by line."""

    command: str
    notes: list[tuple[list[str], str]]  # (gaits, command) of each merged `--write --gaits` run
    detail: list[str]
    mins: list[str]


def _gait_of(line: str) -> str:
    return line.split("|")[1].strip()


def parse_table(text: str, where: str = "the validity table") -> Table:
    """Read a validity table written by `markdown` / `merge`; anything else is refused (one line)."""
    paragraphs = text.rstrip("\n").split("\n\n")
    if len(paragraphs) != 3:
        raise ValueError(f"{where}: expected a header, the period table and the min_period_s table (3 "
                         f"blocks), found {len(paragraphs)} blocks: rewrite it with `oal validity --write`")
    head, detail, mins = (b.split("\n") for b in paragraphs)
    m = _HEADER.match(head[0])
    if m is None:
        raise ValueError(f"{where}: its first line is not `oal validity`'s header: rewrite it with "
                         "`oal validity --write`")
    if m["rule"] != _rule():
        raise ValueError(f"{where}: made with another agreement rule ({m['rule']!r}; now {_rule()!r}): "
                         "re-measure every gait with `oal validity --write`")
    notes = []
    for line in head[1:]:
        n = _NOTE.match(line)
        if n is None:
            raise ValueError(f"{where}: unexpected header line {line!r}")
        notes.append(([g.strip() for g in n["gaits"].split(",")], n["command"]))
    if tuple(detail[:2]) != DETAIL_HEADER or tuple(mins[:2]) != MIN_HEADER:
        raise ValueError(f"{where}: the tables' columns are not `oal validity`'s: rewrite it with "
                         "`oal validity --write`")
    return Table(m["command"], notes, detail[2:], mins[2:])


def _replace(old: Sequence[str], new: Sequence[str]) -> list[str]:
    """Old lines with those of the new lines' gaits replaced where the gait's first line stood (new
    gaits at the end)."""
    names = {_gait_of(line) for line in new}
    out: list[str] = []
    for line in old:
        g = _gait_of(line)
        if g not in names:
            out.append(line)
        elif g not in {_gait_of(x) for x in out}:
            out += [x for x in new if _gait_of(x) == g]
    done = {_gait_of(x) for x in out}
    return out + [x for x in new if _gait_of(x) not in done]


def merge(text: str, rows: Sequence[Row], command: str, where: str = "the validity table") -> str:
    """The committed table with the rows of ``rows``' gaits replaced (or added at the end) and the
    other gaits' rows untouched; a note names these gaits and the command that measured them (an
    earlier note loses the gaits measured again)."""
    t = parse_table(text, where)
    gaits = list(dict.fromkeys(r.gait for r in rows))
    notes = [([g for g in gs if g not in gaits], c) for gs, c in t.notes]
    notes = [(gs, c) for gs, c in notes if gs] + [(gaits, command)]
    head = [f"Quasi-static validity (issue 22): `{t.command}`. {_rule()}"]
    head += [f"Rows of {', '.join(gs)}: `{c}` (merged into this table)." for gs, c in notes]
    lines = [*head, "", *DETAIL_HEADER, *_replace(t.detail, _detail_lines(rows)), "", *MIN_HEADER,
             *_replace(t.mins, _min_lines(rows))]
    return "\n".join(lines) + "\n"


def validity_line(indent: str, min_period_s: float | None, table: str, command: str) -> str:
    """The one-line YAML ``validity`` entry of a gait (flow mapping)."""
    body = yaml.safe_dump(
        {"min_period_s": min_period_s, "table": table, "command": command},
        default_flow_style=True,
        width=10_000,
        sort_keys=False,
    ).strip()
    return f"{indent}validity: {body}\n"


def write_validity(
    gaits: Sequence[Gait], mins: dict[str, float | None], table: str, command: str
) -> list[Path]:
    """Store each gait's min_period_s in its library file, in place (comments kept), and check by reloading.

    The ``validity`` line sits right after the gait's ``name`` line; an existing one is replaced.
    """
    from oal_gait.gaits.library import load_library

    by_file: dict[Path, list[Gait]] = {}
    for g in gaits:
        if g.file is None:
            raise ValueError(f"gait {g.name!r} has no library file to write into")
        by_file.setdefault(Path(g.file), []).append(g)
    for path, members in by_file.items():
        lines = path.read_text().splitlines(keepends=True)
        for g in members:
            pat = re.compile(rf"^(\s*)- name: {re.escape(g.name)}\s*$")
            at = [i for i, line in enumerate(lines) if pat.match(line)]
            if len(at) != 1:
                raise ValueError(f"{path}: expected one '- name: {g.name}' line, found {len(at)}")
            i = at[0]
            m = pat.match(lines[i])
            assert m is not None
            indent = m.group(1) + "  "
            new = validity_line(indent, mins[g.name], table, command)
            if i + 1 < len(lines) and lines[i + 1].startswith(f"{indent}validity:"):
                lines[i + 1] = new
            else:
                lines.insert(i + 1, new)
        path.write_text("".join(lines))
        lib = load_library(path)
        for g in members:
            if lib.get(g.name).min_period_s != mins[g.name]:
                raise ValueError(f"{path}: gait {g.name!r} did not read back its min_period_s")
    return sorted(by_file)
