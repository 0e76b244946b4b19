"""Benchmark: the worst controller step of every scenario against the sampling time dt.

Runs each scenario of a scenario file through the real FMUs (``cosim.simulate``, Gauss-Seidel) and
prints, per scenario, the median and worst ``solve_time`` of the controller's steps, the worst step
as a fraction of dt, the SQP iterations and status of that step and its time, the most SQP
iterations of any step, how many steps took longer than dt, and the machine's load average while it
ran (a wall-clock measurement means little on a loaded machine: the
iteration counts are the deterministic part). Exit status 0 always: timing is reported, not asserted.

    python scripts/bench_worst_step.py [--scenarios FILE] [--scenario NAME ...] [--repeat K]
"""

import argparse
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import cosim  # noqa: E402


def worst_steps(names=None, path=cosim.SCENARIOS, repeat=1):
    """[(name, median_s, worst_s, worst_over_dt, worst_iterations, worst_status, max_iterations,
    steps_over_dt, t_of_worst, load)] per scenario; with ``repeat`` > 1 the per-step minimum over the
    runs (the least disturbed time of each step: the iterations are the same in every run)."""
    scenarios, _ = cosim.load_scenarios(path)
    rows = []
    with cosim.Loop() as loop:
        for name, sc in scenarios.items():
            if names and name not in names:
                continue
            times = []
            for _ in range(repeat):
                res = cosim.simulate(sc, loop=loop)
                times.append(res.data["solve_time"])
            t = np.min(np.vstack(times), axis=0)
            dt = sc["controller"]["dt"]
            worst = int(np.argmax(t))
            rows.append((
                name,
                float(np.median(t)),
                float(t[worst]),
                float(t[worst] / dt),
                int(res.data["iterations"][worst]),
                int(res.data["status"][worst]),
                int(np.max(res.data["iterations"])),
                int(np.sum(t > dt)),
                float(res.data["time"][worst]),
                os.getloadavg()[0],
            ))
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", type=Path, default=cosim.SCENARIOS)
    parser.add_argument("--scenario", action="append")
    parser.add_argument("--repeat", type=int, default=1)
    args = parser.parse_args(argv)
    print(f"{'scenario':28s} {'median ms':>9s} {'worst ms':>9s} {'worst/dt':>8s} {'its':>4s} {'st':>3s} "
          f"{'max its':>7s} {'>dt':>4s} {'at t s':>7s} {'load':>5s}")
    rows = worst_steps(args.scenario, args.scenarios, args.repeat)
    for name, med, worst, frac, its, st, max_its, over, at, load in rows:
        print(f"{name:28s} {med * 1e3:9.2f} {worst * 1e3:9.1f} {frac:8.3f} {its:4d} {st:3d} {max_its:7d} {over:4d} "
              f"{at:7.1f} {load:5.1f}", flush=True)


if __name__ == "__main__":
    main()
