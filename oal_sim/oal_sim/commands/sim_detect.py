"""`oal sim-detect`: proprioceptive (and lab) contact detection measured against the simulator's contacts."""

from __future__ import annotations

import argparse
import json
from typing import Any


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "sim-detect",
        help="contact detection (proprioceptive, lab) against the simulator's true contacts",
        description="Run open-loop gaits in seeded arenas on the simulator, read the servos' present load "
        "through the AX-12A register model (config/servo_load.yaml) and their positions in ticks, and "
        "measure ProprioPerception (and LabPerception on the simulated markers) against the World's "
        "contacts: detection rate within 0.25 s on links 1 to 3 (paper i0, head = 1), latency, false "
        "alarms per gait cycle and per update; proprioceptive_pm1 also counts a report on a neighbouring "
        "link (same side) as right (docs/perception.md).",
    )
    p.add_argument("--arenas", default="sparse_posts,dense_posts", help="comma-separated arena names")
    p.add_argument("--seeds", default="1-4", help="arena seeds, e.g. 1-4 or 1,3,7 (default 1-4)")
    p.add_argument("--gaits", default="head_contact_left_ellipse,refined_link1_left,travelling_wave",
                   help="comma-separated gait names")
    p.add_argument("--cycles", type=int, default=3, help="gait cycles after the half-period ramp (default 3)")
    p.add_argument("--period", type=float, default=4.0, help="gait period in s (default 4)")
    p.add_argument("--steps-per-cycle", type=int, default=100,
                   help="simulation steps per cycle = joint_states updates (default 100: 25 Hz at 4 s)")
    p.add_argument("--load-model", default="config",
                   help="'config' (config/servo_load.yaml), a file of that format, or 'exact'")
    p.add_argument("--no-lab", action="store_true", help="skip lab perception")
    p.add_argument("--jobs", type=int, default=1, help="worker processes (default 1)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--contacts", action="store_true",
                   help="also print every true contact on links 1 to 3: its force, the torque change it "
                   "causes per joint (the World's servo torques minus free ground at the same shape and "
                   "rate) and what the present load register reports of it, its category and latency")
    p.add_argument("--save", metavar="PATH", help="also pickle the per-case results (events, latencies, "
                   "each update's evidence) for oal_sim.detection.rescore")
    p.set_defaults(func=run)


def _seeds(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        lo, sep, hi = part.strip().partition("-")
        try:
            a, b = int(lo), int(hi) if sep else int(lo)
        except ValueError:
            raise SystemExit(f"oal sim-detect: --seeds: {part!r} is not N or N-M") from None
        if b < a or a < 0:
            raise SystemExit(f"oal sim-detect: --seeds: bad range {part!r}")
        out.extend(range(a, b + 1))
    return out


def run(args: argparse.Namespace) -> int:
    import math

    from oal_description.arena import ArenaConfigError, load_arena
    from oal_driver.mock.load_register import LoadRegisterError, load_noise
    from oal_gait.gaits.library import GaitLibraryError, find_gait
    from oal_sim.detection import cases, contact_table, run_cases, summarize

    if args.cycles < 1 or args.steps_per_cycle < 8 or args.jobs < 1:
        raise SystemExit("oal sim-detect: need --cycles >= 1, --steps-per-cycle >= 8 and --jobs >= 1")
    if not (math.isfinite(args.period) and args.period > 0):
        raise SystemExit(f"oal sim-detect: --period must be a finite number > 0, got {args.period}")
    arenas = [a.strip() for a in args.arenas.split(",") if a.strip()]
    gaits = [g.strip() for g in args.gaits.split(",") if g.strip()]
    try:
        for a in arenas:
            load_arena(a)
        for g in gaits:
            find_gait(g)
        noise = None if args.load_model == "exact" else load_noise(
            None if args.load_model == "config" else args.load_model)
    except (ArenaConfigError, GaitLibraryError, LoadRegisterError) as exc:
        raise SystemExit(f"oal sim-detect: {exc}") from None
    items = cases(arenas, _seeds(args.seeds), gaits, args.cycles, args.period, args.steps_per_cycle)
    results = run_cases(items, noise, jobs=args.jobs, lab=not args.no_lab, contacts=args.contacts)
    if args.save:
        import pickle
        from pathlib import Path

        Path(args.save).write_bytes(pickle.dumps(results))
    summary = summarize(results)
    if args.contacts:
        summary["contacts"] = contact_table(results)
    summary["load_model"] = args.load_model
    summary["period_s"] = args.period
    summary["update_hz"] = args.steps_per_cycle / args.period
    if args.json:
        print(json.dumps(summary, indent=1))
        return 0
    print(f"contact detection on links {summary['links_paper_i0']} (paper i0, head = 1) within "
          f"{summary['window_s']} s; joint_states at {summary['update_hz']:g} Hz")
    if args.contacts:
        _print_contacts(summary["contacts"])
    print(f"{'arena':14s} {'source':18s} {'events':>6s} {'rate':>6s} {'clean':>9s} {'all links':>9s} "
          f"{'lat med':>7s} {'lat p90':>7s} {'FA/cycle':>8s} {'FA/upd':>7s}")
    for arena, e in summary["per_arena"].items():
        for src in ("proprioceptive", "proprioceptive_pm1", "lab"):
            if src not in e:
                continue
            m = e[src]

            def f(x: float | None, d: int = 3) -> str:
                return "-" if x is None else f"{x:.{d}f}"

            clean = f"{f(m['detection_rate_clean'], 2)}/{m['events_clean']}"
            print(f"{arena:14s} {src:18s} {m['events']:6d} {f(m['detection_rate'], 2):>6s} {clean:>9s} "
                  f"{f(m['detection_rate_all_links'], 2):>9s} {f(m['latency_median_s'], 2):>7s} "
                  f"{f(m['latency_p90_s'], 2):>7s} {f(m['false_alarms_per_gait_cycle']):>8s} "
                  f"{f(m['false_alarms_per_update'], 4):>7s}")
    return 0


def _print_contacts(rows: list[dict[str, Any]]) -> None:
    """One line per contact: case, link (paper i0) and side, force, torque change and register view (mN m)."""
    print("contacts on links 1-3 (paper i0): the step of the first 0.25 s where the post moves the torques "
          "most; dtau = World torques - free ground (mN m, joints head to tail), reg = present load - free "
          "ground; categories: overlap = another contact on, frontal = post ahead of the tip, "
          "short < 0.05 s, weak < 0.5 N")
    for r in rows:
        def mnm(v: list[float]) -> str:
            return " ".join(f"{1000 * x:+5.0f}" for x in v)

        lat = r["latency_s"]
        print(f"{r['arena']:12s} {r['seed']:5d} {r['gait'][:16]:16s} t0 {r['t0']:6.2f} i0 {r['i0']} side "
              f"{r['side']:+d} F {r['force_n']:5.2f} N  dtau [{mnm(r['dtau_nm'])}]  "
              f"reg [{mnm(r['register_nm'])}]"
              f"  {','.join(r['categories']) or 'clean'}  lat {'-' if lat is None else f'{lat:.2f}'}")
