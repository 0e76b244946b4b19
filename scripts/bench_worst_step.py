"""Benchmark: the worst controller step of every scenario, and of a campaign, against the sampling time dt.

Runs each scenario of a scenario file through the real FMUs (``cosim.simulate``, Gauss-Seidel) and
prints, per scenario, the median and worst ``solve_time`` of the controller's steps, the worst step
as a fraction of dt, the SQP iterations and status of that step and its time, the most SQP and
interior-point iterations of any step (``qp_iterations``, bounded by ``max_qp_iterations`` plus one
QP's own limit), how many steps took longer than dt, and the machine's load average while it ran (a
wall-clock measurement means little on a loaded machine: the iteration counts are the deterministic
part); then the worst step per scenario class (the paper's approaches A and B, minimum time, the task
suite). ``--campaign DIR`` summarises a campaign's results (``scripts/campaign.py``) instead, per class
of problem (obstacles at rest or some moving) and per status of the worst step. Exit status 0
always: timing is reported, not asserted.

    python scripts/bench_worst_step.py [--scenarios FILE] [--scenario NAME ...] [--repeat K]
    python scripts/bench_worst_step.py --campaign target/campaigns/user_task
"""

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import cosim  # noqa: E402


def scenario_class(name):
    """The class of a scenario of scripts/scenarios.toml: paper A / paper B / minimum time / task suite
    / the safe answer's replayed Monte Carlo problems."""
    if name.startswith("task_"):
        return "task suite"
    if name.startswith("MT_"):
        return "minimum time"
    if name.startswith("safe_answer_"):
        return "safe answer"
    return f"paper {name[0]}"


def worst_steps(names=None, path=cosim.SCENARIOS, repeat=1):
    """[(name, median_s, worst_s, worst_over_dt, worst_iterations, worst_status, max_iterations,
    steps_over_dt, t_of_worst, load, max_qp_iterations)] per scenario; with ``repeat`` > 1 the
    per-step minimum over the runs (the least disturbed time of each step: the iterations are the
    same in every run)."""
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
                int(np.max(res.data["qp_iterations"])),
            ))
    return rows


def campaign_classes(out):
    """Per class of a campaign's problems: (class, problems, worst step [s], problems with a step
    over dt, steps over dt, most interior-point iterations of a step, most SQP iterations)."""
    import pyarrow.parquet as pq

    rows = [r for r in pq.read_table(Path(out) / "results.parquet").to_pylist() if not r.get("error")]
    dt = 0.1
    meta = Path(out) / "campaign.json"
    if meta.exists():
        import campaign

        c = campaign.load_campaign(json.loads(meta.read_text())["file"])
        dt = campaign.base_scenario(c)["controller"]["dt"]

    def moving(r):
        return bool(json.loads(r.get("p.motion") or "[]"))

    classes = {"all": rows, "obstacles at rest": [r for r in rows if not moving(r)],
               "some obstacle moving": [r for r in rows if moving(r)]}
    for status in sorted({r["worst_step_status"] for r in rows}):
        classes[f"worst step status {status}"] = [r for r in rows if r["worst_step_status"] == status]
    out_rows = []
    for name, rs in classes.items():
        if not rs:
            continue
        out_rows.append((name, len(rs), max(r["solve_time_max"] for r in rs), sum(r["steps_over_dt"] > 0 for r in rs),
                         sum(r["steps_over_dt"] for r in rs), max(r["qp_iterations_max"] for r in rs),
                         max(r["iterations_max"] for r in rs)))
    return out_rows, dt


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", type=Path, default=cosim.SCENARIOS)
    parser.add_argument("--scenario", action="append")
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--campaign", type=Path, metavar="DIR", help="summarise a campaign's results instead")
    args = parser.parse_args(argv)
    if args.campaign:
        rows, dt = campaign_classes(args.campaign)
        print(f"{args.campaign} (dt = {dt} s), load {os.getloadavg()[0]:.1f} now")
        print(f"{'class':28s} {'problems':>8s} {'worst ms':>9s} {'problems >dt':>12s} {'steps >dt':>9s} "
              f"{'max qp its':>10s} {'max its':>7s}")
        for name, n, worst, over_p, over_s, qp, its in rows:
            print(f"{name:28s} {n:8d} {worst * 1e3:9.1f} {over_p:12d} {over_s:9d} {qp:10d} {its:7d}")
        return
    print(f"{'scenario':28s} {'median ms':>9s} {'worst ms':>9s} {'worst/dt':>8s} {'its':>4s} {'st':>3s} "
          f"{'max its':>7s} {'max qp':>6s} {'>dt':>4s} {'at t s':>7s} {'load':>5s}")
    rows = worst_steps(args.scenario, args.scenarios, args.repeat)
    for name, med, worst, frac, its, st, max_its, over, at, load, max_qp in rows:
        print(f"{name:28s} {med * 1e3:9.2f} {worst * 1e3:9.1f} {frac:8.3f} {its:4d} {st:3d} {max_its:7d} {max_qp:6d} "
              f"{over:4d} {at:7.1f} {load:5.1f}", flush=True)
    print(f"\n{'class':28s} {'scenarios':>9s} {'worst ms':>9s} {'steps >dt':>9s} {'max qp its':>10s}")
    for cls in sorted({scenario_class(r[0]) for r in rows}):
        rs = [r for r in rows if scenario_class(r[0]) == cls]
        print(f"{cls:28s} {len(rs):9d} {max(r[2] for r in rs) * 1e3:9.1f} {sum(r[7] for r in rs):9d} "
              f"{max(r[10] for r in rs):10d}")


if __name__ == "__main__":
    main()
