"""`oal closed-loop-bench`: closed loop (lab, proprioceptive) against open-loop gaits over seeded arenas."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "closed-loop-bench", help="benchmark the closed loop against every open-loop gait (issue 20)",
        description="Screen every open-loop gait's start phase on the design seeds, then run the open-loop "
                    "gaits at their best phase and the closed loop (lab, proprioceptive) on the test seeds "
                    "of sparse, dense and beyond-reach posts (oal_sim.closed_loop_bench; "
                    "docs/closed-loop.md).")
    p.add_argument("--seeds", type=int, default=50, help="test arenas per arena type (default 50)")
    p.add_argument("--design-seeds", type=int, default=4, help="design arenas per type (default 4)")
    p.add_argument("--cycles", type=int, default=10, help="cycles per trial (default 10)")
    p.add_argument("--horizons", default="3,10", help="horizons reported, cycles (default 3,10)")
    p.add_argument("--period", type=float, default=16.0, help="gait period in s (default 16)")
    p.add_argument("--steps-per-cycle", type=int, default=50, help="simulation steps per cycle (default 50)")
    p.add_argument("--top", type=int, default=0,
                   help="open-loop gaits per arena type kept for the test seeds, best on the design seeds, "
                        "plus the travelling wave (default 0: all)")
    p.add_argument("--on", choices=("test", "design"), default="test",
                   help="evaluate on the test seeds (default) or on the design seeds (tuning only)")
    p.add_argument("--arenas", default=",".join(("sparse_posts", "dense_posts", "beyond_reach_posts")),
                   help="arena types, comma separated (default all three)")
    p.add_argument("--controllers", default="lab,proprioceptive",
                   help="closed-loop controllers run (default lab,proprioceptive)")
    p.add_argument("--gaits", default="",
                   help="open-loop gaits run, comma separated (default: the screening's, see --top)")
    p.add_argument("--lab-planner", default="lookahead", choices=("atlas", "lookahead"),
                   help="the lab controller's planner (default lookahead)")
    p.add_argument("--start", default="fixed", choices=("fixed", "best"),
                   help="the controllers' first gait: fixed (head_contact_left_ellipse at its best design "
                        "phase, default) or best (the open-loop gait that went furthest on the design seeds "
                        "of that arena type, at its best phase)")
    p.add_argument("--proprio-planner", default="atlas", choices=("atlas", "lookahead"),
                   help="the proprioceptive controller's planner (default atlas)")
    p.add_argument("--screening", default=None, help="reuse the screening of an earlier --json output")
    p.add_argument("--screen-only", action="store_true",
                   help="only the design-seed screening (write it with --json, reuse it with --screening)")
    p.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    p.add_argument("--json", default=None, metavar="FILE", help="write the full result as JSON")
    p.add_argument("--plot", default=None, metavar="FILE", help="write the bar chart (PNG)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import json
    import time
    from pathlib import Path

    from oal_sim.closed_loop_bench import (
        OPEN_LOOP_GAITS,
        BenchError,
        BenchSettings,
        evaluate,
        judge,
        plot_bench,
        screen,
    )

    try:
        horizons = tuple(int(h) for h in args.horizons.split(","))
        st = BenchSettings(seeds=args.seeds, design_seeds=args.design_seeds, cycles=args.cycles,
                           horizons=horizons, period_s=args.period, steps_per_cycle=args.steps_per_cycle,
                           jobs=args.jobs, top=args.top, on=args.on, arenas=tuple(args.arenas.split(",")),
                           controllers=tuple(c for c in args.controllers.split(",") if c),
                           gaits=tuple(g for g in args.gaits.split(",") if g),
                           lab_planner=args.lab_planner, proprio_planner=args.proprio_planner,
                           start=args.start)
    except (ValueError, BenchError) as exc:
        raise SystemExit(f"oal closed-loop-bench: {exc}") from None
    t0 = time.perf_counter()
    if args.screening:
        try:
            screening = json.loads(Path(args.screening).read_text())["screening"]
        except (OSError, KeyError, json.JSONDecodeError) as exc:
            raise SystemExit(f"oal closed-loop-bench: --screening {args.screening}: {exc}") from None
    else:
        screening = screen(st, st.gaits or OPEN_LOOP_GAITS)
    if args.screen_only:
        if args.json:
            Path(args.json).write_text(json.dumps({"settings": {**st.__dict__, "horizons": list(st.horizons)},
                                                   "screening": screening}, indent=1))
        for a, table in screening["table"].items():
            for g, e in sorted(table.items(), key=lambda x: -max(x[1]["mean_by_phase_bl"].values())):
                m = e["mean_by_phase_bl"]
                print(f"{a:20s} {g:28s} best phase {e['best_phase']:.2f}: "
                      + " ".join(f"{v:+.3f}" for v in m.values()))
        print(f"screening: {screening['trials']} trials, {screening['cpu_s']:.0f} s CPU, "
              f"{time.perf_counter() - t0:.0f} s wall")
        return 0
    ev = evaluate(st, screening)
    res = judge(st, ev["rows"])
    wall = time.perf_counter() - t0
    cpu: dict[str, list[float]] = {}
    for r in ev["rows"]:
        cpu.setdefault(f"{r['kind']} {r['arena']}", []).append(r["cpu_s"])
    per_trial = {k: sum(v) / len(v) for k, v in sorted(cpu.items())}
    out = {"settings": {**st.__dict__, "horizons": list(st.horizons)}, "seeds": ev["seeds"],
           "cpu_s_per_trial": per_trial,
           "screening": screening, **res, "wall_s": wall, "evaluation_cpu_s": ev["cpu_s"],
           "evaluation_wall_s": ev["wall_s"], "trials": len(ev["rows"]), "rows": ev["rows"]}
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(out, indent=1))
    if args.plot:
        plot_bench(res, Path(args.plot))
    for a, per_h in res["by_arena"].items():
        for h, e in per_h.items():
            line = [f"{a} {h} cycles:"]
            for n, c in sorted(e["configs"].items()):
                m = c["mean_bl_per_cycle"]
                line.append(f"  {n:28s} {m['mean']:+.3f} [{m['ci95'][0]:+.3f}, {m['ci95'][1]:+.3f}] BL/cycle"
                            f"  jam {c['jam_fraction']:.2f} stuck {c['stuck_fraction']:.2f}")
            for c in ("closed_loop_lab", "closed_loop_proprioceptive"):
                if c in e:
                    d = e[c]["minus_best_open_loop"]
                    ratio = e[c]["ratio_to_best_open_loop"]
                    line.append(f"  {c} - {e['best_open_loop']}: {d['mean']:+.3f} [{d['ci95'][0]:+.3f}, "
                                f"{d['ci95'][1]:+.3f}]"
                                + (f", ratio {ratio:.2f}" if ratio is not None else ""))
            line.append(f"  targets: {e['targets']}")
            print("\n".join(line))
    print("CPU s per trial: " + ", ".join(f"{k} {v:.1f}" for k, v in per_trial.items()))
    print(f"{len(ev['rows'])} trials, {len(res['errors'])} failed; evaluation {ev['wall_s']:.0f} s wall, "
          f"{ev['cpu_s']:.0f} s CPU; total {wall:.0f} s")
    return 0
