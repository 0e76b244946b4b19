"""Real-time check of approach 2 (minimum time): every ``MT_*`` scenario of ``scripts/scenarios.toml``
through both FMUs (``cosim.simulate``), with the controller's own ``solve_time`` output of every step.

Prints, per scenario: the physical limit (``scripts/min_time.py``), the arrival and their ratio, the
worst and median time of the steps that search (horizon_used > 0) [ms], the most SQP iterations of a step, the decided horizons, the
plant's minimum clearance and its fastest joint against the limit, and the machine's load average
(the steps share the cores with whatever else runs). ``--repeat R`` runs each scenario R times and
reports the worst step over all runs and the median over all steps.

    python3 scripts/min_time_steps.py [--repeat 3] [--ordering jacobi] [MT_N25 ...]
"""

import argparse
import os
import sys

import numpy as np

import cosim

#: the physical limit per scenario [s]: ``scripts/min_time.py --tasks`` (the task of the same name)
MINIMUM_TIME = {
    "MT_N25": 1.6,
    "MT_above_right": 1.7,
    "MT_below_right": 1.8,
    "MT_left_horizontal": 1.5,
    "MT_near_torque_limit": 1.8,
    "MT_two_obstacles": 1.9,
    "MT_three_obstacles": 2.1,
    "MT_from_hanging": 1.5,
    "MT_relative_paper": 1.8,
}


def measure(name, repeat=1, ordering="gauss-seidel"):
    """One row of the table: the checks of the first run, the step times of all runs."""
    sc = cosim.get_scenario(name)
    loop = cosim.Loop()
    times, chk, d = [], None, None
    try:
        for _ in range(repeat):
            res = cosim.simulate(sc, ordering=ordering, loop=loop)
            d = res.data if d is None else d
            chk = chk or cosim.checks(res, sc)
            # the steps that search (the regulator's take microseconds)
            times.append(res.data["solve_time"][res.data["horizon_used"] > 0])
    finally:
        loop.close()
    t = np.concatenate(times)
    horizons = d["horizon_used"][d["horizon_used"] > 0]
    arrival = chk["convergence_time"]
    limit = MINIMUM_TIME.get(name)
    omega = max(m / lim for m, lim in zip(chk["max_abs_omega"], chk["omega_max"]))
    return {
        "name": name,
        "limit": limit,
        "arrival": arrival,
        "ratio": arrival / limit if arrival is not None and limit else None,
        "worst_ms": 1e3 * float(t.max()),
        "median_ms": 1e3 * float(np.median(t)),
        "max_iterations": int(d["iterations"].max()),
        "horizons": f"{horizons[0]}..{horizons[-1]} ({horizons.size} steps)" if horizons.size else "-",
        "clearance": chk["min_clearance"],
        "omega_ratio": omega,
        "statuses": sorted(int(v) for v in np.unique(d["status"])),
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", help="scenarios (default: every MT_*)")
    ap.add_argument("--repeat", type=int, default=1, help="runs per scenario (default 1)")
    ap.add_argument("--ordering", choices=cosim.ORDERINGS, default="gauss-seidel")
    a = ap.parse_args(argv)
    scenarios, _ = cosim.load_scenarios()
    names = a.names or [n for n in scenarios if n.startswith("MT_")]
    print(f"load average before: {' '.join(f'{v:.2f}' for v in os.getloadavg())} on {os.cpu_count()} cores; "
          f"{a.ordering}, {a.repeat} run(s) per scenario")
    print("| scenario | minimum time [s] | arrival [s] | ratio | worst step [ms] | median search step [ms] | "
          "max SQP it of a step | horizons | clearance [m] | max omega / limit | statuses |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    worst = 0.0
    for name in names:
        r = measure(name, a.repeat, a.ordering)
        worst = max(worst, r["worst_ms"])
        fmt = lambda v, f: "-" if v is None else format(v, f)  # noqa: E731
        print(f"| {name} | {fmt(r['limit'], '.1f')} | {fmt(r['arrival'], '.1f')} | {fmt(r['ratio'], '.2f')} | "
              f"{r['worst_ms']:.1f} | {r['median_ms']:.1f} | {r['max_iterations']} | {r['horizons']} | "
              f"{r['clearance']:+.3f} | {r['omega_ratio']:.4f} | {r['statuses']} |", flush=True)
    print(f"worst step of all: {worst:.1f} ms; load average after: "
          f"{' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
