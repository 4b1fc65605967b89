"""Benchmark of the look-ahead's plan (issue 20): CPU and wall per plan, this code against a reference commit.

The plans are the recorded look-ahead jobs of tests/data/lookahead_jobs.json (16 predict calls of
four lab closed-loop trials: sparse_posts and beyond_reach_posts, seeds 1 and 2, 16 s period, 21
candidates one cycle each, half a cycle of planning latency), replayed trial by trial with one
predictor per trial as the trials ran them (oal_sim.lookahead_jobs). Each code version runs in its
own process: the reference (default a19eb69, main before the look-ahead was made cheaper, issue 20)
from a `git archive` of that commit put first on PYTHONPATH, then this tree; --repeat N alternates
them N times and keeps each job's fastest run. Both must reproduce the recorded predictions
("max diff", BL or rad; 0 = bit for bit). Solves = step programs (Clarabel) per plan, the same in
both when the answers are. The load average is printed before and after: the machine is shared,
wall time grows with it, CPU time much less.

Usage: .venv/bin/python benchmarks/bench_lookahead.py [--ref COMMIT] [--repeat N] [--jobs N]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
JOBS = ROOT / "tests" / "data" / "lookahead_jobs.json"
REFERENCE = "a19eb69"
PACKAGES = ("oal_description", "oal_gait", "oal_sim", "oal_control", "oal_tracking", "oal_driver",
            "oal_bringup")


def worker(n_jobs: int) -> int:
    """Replay the jobs with the oal packages found on the path; print one JSON line per job."""
    # the replay module of this tree, loaded by path: the reference commit may not have it, and it uses
    # only the predictor's public interface, so it runs the reference's predictor when that is on the path
    path = ROOT / "oal_sim" / "oal_sim" / "lookahead_jobs.py"
    spec = importlib.util.spec_from_file_location("lookahead_jobs", path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # (its dataclasses look their module up)
    spec.loader.exec_module(mod)
    from oal_description.robot import load_robot
    from oal_sim import lookahead

    jobs = mod.load_jobs(JOBS)[:n_jobs]
    for r in mod.replay(load_robot(), jobs):
        print(json.dumps({"cpu": r.cpu_s, "wall": r.wall_s, "solves": r.solves, "diff": r.max_diff,
                          "code": lookahead.__file__}), flush=True)
    return 0


def run(paths: list[Path], n_jobs: int) -> list[dict[str, float]]:
    env = dict(os.environ)
    if paths:
        env["PYTHONPATH"] = os.pathsep.join([str(p) for p in paths] + [env.get("PYTHONPATH", "")])
    out = subprocess.run([sys.executable, __file__, "--worker", "--jobs", str(n_jobs)], env=env, check=True,
                         stdout=subprocess.PIPE, text=True).stdout
    return [json.loads(line) for line in out.splitlines() if line.startswith("{")]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ref", default=REFERENCE, help=f"reference commit (default {REFERENCE})")
    ap.add_argument("--repeat", type=int, default=1, help="runs of each version, alternating (default 1)")
    ap.add_argument("--jobs", type=int, default=16, help="first N recorded jobs (default all 16)")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        return worker(args.jobs)
    print(f"look-ahead plans: {args.jobs} recorded jobs ({JOBS.relative_to(ROOT)}), reference {args.ref}, "
          f"repeat {args.repeat}; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    with tempfile.TemporaryDirectory() as tmp:
        archive = Path(tmp) / "ref.tar"
        subprocess.run(["git", "-C", str(ROOT), "archive", "-o", str(archive), args.ref], check=True)
        with tarfile.open(archive) as tar:
            tar.extractall(Path(tmp) / "ref", filter="data")
        ref_paths = [Path(tmp) / "ref" / p for p in PACKAGES]
        best: dict[str, list[dict[str, float]]] = {}
        for _ in range(args.repeat):
            for name, paths in (("reference", ref_paths), ("this tree", [])):
                rows = run(paths, args.jobs)
                if paths and not all(r["code"].startswith(tmp) for r in rows):
                    raise SystemExit(f"the reference run did not use the reference's code: {rows[0]['code']}")
                prev = best.get(name)
                best[name] = rows if prev is None else [min(a, b, key=lambda r: r["cpu"]) for a, b in
                                                        zip(prev, rows, strict=True)]
    print(f"{'code':<10} {'plans':>5} {'CPU s/plan':>10} {'wall s/plan':>11} {'solves/plan':>11} "
          f"{'max diff':>9}")
    for name, rows in best.items():
        n = len(rows)
        cpu, wall, solves = (sum(r[k] for r in rows) / n for k in ("cpu", "wall", "solves"))
        diff = max(r["diff"] for r in rows)
        print(f"{name:<10} {n:>5} {cpu:>10.2f} {wall:>11.2f} {solves:>11.0f} {diff:>9.2g}")
    ref, new = best["reference"], best["this tree"]
    cpu_ratio = sum(r["cpu"] for r in ref) / sum(r["cpu"] for r in new)
    wall_ratio = sum(r["wall"] for r in ref) / sum(r["wall"] for r in new)
    print(f"reference / this tree: CPU {cpu_ratio:.2f}x, wall {wall_ratio:.2f}x; "
          f"load average after {os.getloadavg()[0]:.1f}")
    return 0 if all(r["diff"] == 0.0 for r in ref + new) else 1


if __name__ == "__main__":
    raise SystemExit(main())
