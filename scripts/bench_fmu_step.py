"""Time the controller FMU's fmi2DoStep as a user of fmpy does, against IPOPT's per-step time.

Usage (from the repository root, after `source scripts/venv.sh` and `$PY scripts/build_fmus.py`)::

    $PY scripts/bench_fmu_step.py                   # 5 rounds of the swing (first 5 s of A N=20 Q15)
    $PY scripts/bench_fmu_step.py --rounds 9 --stop-time 5 --json-out fmu_step.json

The controller FMU (target/fmu/arm_nmpc.fmu) is coupled to the plant FMU (two_link_arm.fmu) through
fmpy's low-level API (``fmpy.fmi2.FMU2Slave``, one master step: the plant's state into the
controller, ``ctrl.doStep``, its command into the plant, ``plant.doStep``), on cosim.py's scenario
A_N20_Q15 with the controller's defaults otherwise (swept rows on), and approach A, N = 20 and
forward Euler set explicitly so the OCP stays the peer's if the defaults move. Each ``ctrl.doStep``
is timed with ``time.perf_counter`` around the fmpy call, beside the FMU's own ``solve_time`` output.
In the same run, in turn: the same loop with ``swept_clearance = false`` (the peer's node-only
obstacle constraint), and CasADi + IPOPT's closed loop on the same OCP without swept rows
(``bench_peer.py``'s A20Q15, ``peer_casadi.py``), each timed per solver call.

Where the time goes: fmpy's own call overhead (the median of ``getReal`` of one variable, and of
the loop's ``setReal`` of four inputs plus ``getReal`` of two outputs), the plant's ``doStep`` (an
FMU call whose work is a few microseconds of integration), ``doStep - solve_time`` (the FMU's work
outside the solve: the planner's checks, outputs, and fmpy's call), and the swept rows' share
(``doStep`` with them minus without). The ratios are IPOPT's over ``ctrl.doStep``'s: issue 17 asks
for at least 20x at the median and 50x at the worst step. Each number is the median over the rounds.
"""

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import bench_peer  # noqa: E402
import cosim  # noqa: E402
import peer_casadi as pc  # noqa: E402
from fmu_tools import STATE, Slave  # noqa: E402

SCENARIO = "A_N20_Q15"
PEER_SCENARIO = "A20Q15"
# The peer's OCP, whatever the FMU's defaults for these become.
PINNED = {"approach": 0, "horizon": 20, "integrator": 0}
SHOWN = (
    "approach",
    "horizon",
    "integrator",
    "mode",
    "qp_solver",
    "swept_clearance",
    "clearance_margin",
    "max_iterations",
    "time_limit",
    "q1",
    "q2",
    "q3",
    "q4",
    "r1",
    "r2",
)
MEDIAN_TARGET = 20.0
WORST_TARGET = 50.0
CALLS = 2000


def _vrs(slave, names):
    return [slave.vars[n].valueReference for n in names]


def fmu_loop(stop_time, swept=None):
    """One closed loop through both FMUs; per-step times and the controller's outputs."""
    scenario = cosim.get_scenario(SCENARIO)
    dt = scenario.get("dt", pc.PAPER_DT)
    params = {**cosim.applied_parameters(scenario, "arm_nmpc"), **PINNED}
    if swept is not None:
        params["swept_clearance"] = swept
    with Slave("arm_nmpc") as c, Slave("two_link_arm") as p:
        p.initialize(**cosim.applied_parameters(scenario, "two_link_arm"))
        c.initialize(**params)
        shown = {n: c.get(n) for n in SHOWN}
        x_vr, cx_vr = _vrs(p, STATE), _vrs(c, STATE)
        u_vr, pu_vr = _vrs(c, ("u1", "u2")), _vrs(p, ("u1", "u2"))
        st_vr, status_vr, it_vr = _vrs(c, ("solve_time",)), _vrs(c, ("status",)), _vrs(c, ("iterations",))
        cf, pf = c.fmu, p.fmu
        steps = []
        t = 0.0
        for _ in range(int(round(stop_time / dt))):
            x = pf.getReal(x_vr)
            cf.setReal(cx_vr, x)
            t0 = time.perf_counter()
            cf.doStep(t, dt)
            t1 = time.perf_counter()
            u = cf.getReal(u_vr)
            pf.setReal(pu_vr, u)
            t2 = time.perf_counter()
            pf.doStep(t, dt)
            t3 = time.perf_counter()
            steps.append(
                {
                    "t": t,
                    "x": list(x),
                    "u": list(u),
                    "do_step": t1 - t0,
                    "solve_time": cf.getReal(st_vr)[0],
                    "status": cf.getInteger(status_vr)[0],
                    "iterations": cf.getInteger(it_vr)[0],
                    "plant_do_step": t3 - t2,
                }
            )
            t += dt
        overhead = call_overhead(c, cx_vr, u_vr)
        clearance = p.get("clearance")
    return {"steps": steps, "parameters": shown, "overhead": overhead, "last_clearance": clearance}


def call_overhead(slave, in_vr, out_vr, calls=CALLS):
    """fmpy's per-call cost on a live instance: median of getReal(1), and of setReal(4) + getReal(2)."""
    f = slave.fmu
    one = [out_vr[0]]
    x = f.getReal(in_vr)
    get1, exchange = [], []
    for _ in range(calls):
        t0 = time.perf_counter()
        f.getReal(one)
        t1 = time.perf_counter()
        f.setReal(in_vr, x)
        f.getReal(out_vr)
        t2 = time.perf_counter()
        get1.append(t1 - t0)
        exchange.append(t2 - t1)
    return {"get_real_1": float(np.median(get1)), "set4_get2": float(np.median(exchange))}


def ipopt_loop(setup, stop_time):
    run = pc.closed_loop(setup, pc.default_x0(setup["convention"]), stop_time)
    return {"steps": run["steps"]}


def stats(times):
    t = np.asarray(times, dtype=float)
    return {
        "median": float(np.median(t)),
        "p95": float(np.percentile(t, 95)),
        "max": float(np.max(t)),
        "first": float(t[0]),
        "max_warm": float(np.max(t[1:])) if t.size > 1 else None,
    }


def median_over(rounds, key):
    """Each statistic of ``key`` as the median over the rounds."""
    per = [stats([s[key] for s in r["steps"]]) for r in rounds]
    return {k: (float(np.median([p[k] for p in per])) if per[0][k] is not None else None) for k in per[0]}


def _ms(v):
    return "-" if v is None else f"{v * 1e3:.4g}"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--stop-time", type=float, default=5.0, help="closed-loop duration [s] (the swing)")
    ap.add_argument("--rounds", type=int, default=5, help="cycles of the three loops (alternating)")
    ap.add_argument("--json-out", help="write every round's steps to this JSON file")
    args = ap.parse_args(argv)
    if args.rounds < 1:
        ap.error("--rounds must be >= 1")
    setup = bench_peer.build_scenario(PEER_SCENARIO)
    print(f"load average before the run: {os.getloadavg()[0]:.2f} (2-core machine; timings are wall time)")
    runs = {"swept": [], "node": [], "ipopt": []}
    for _ in range(args.rounds):
        runs["swept"].append(fmu_loop(args.stop_time))
        runs["node"].append(fmu_loop(args.stop_time, swept=False))
        runs["ipopt"].append(ipopt_loop(setup, args.stop_time))
    first = runs["swept"][0]
    n = len(first["steps"])
    print(f"controller FMU parameters (scenario {SCENARIO}, PINNED set, the rest the FMU's defaults):")
    print("   " + ", ".join(f"{k} = {v}" for k, v in first["parameters"].items()))
    print(f"{n} steps of {args.stop_time:g} s, {args.rounds} round(s) in turn: FMU swept rows on, off, IPOPT")
    rows = (
        ("ctrl.doStep, swept rows on (FMU default)", median_over(runs["swept"], "do_step")),
        ("   its solve_time output", median_over(runs["swept"], "solve_time")),
        ("ctrl.doStep, swept rows off", median_over(runs["node"], "do_step")),
        ("   its solve_time output", median_over(runs["node"], "solve_time")),
        ("plant.doStep", median_over(runs["swept"], "plant_do_step")),
        ("IPOPT solve, peer OCP (no swept rows)", median_over(runs["ipopt"], "solve_time")),
    )
    print(f"{'per step [ms]':44}{'median':>10}{'p95':>10}{'worst':>10}{'first':>10}{'worst warm':>12}")
    for label, s in rows:
        print(
            f"{label:44}{_ms(s['median']):>10}{_ms(s['p95']):>10}{_ms(s['max']):>10}"
            f"{_ms(s['first']):>10}{_ms(s['max_warm']):>12}"
        )
    over = {k: float(np.median([r["overhead"][k] for r in runs["swept"]])) for k in first["overhead"]}
    gap = [s["do_step"] - s["solve_time"] for r in runs["swept"] for s in r["steps"]]
    print("where the time goes (medians):")
    print(f"   fmpy getReal of 1 variable:            {over['get_real_1'] * 1e6:8.1f} us")
    print(f"   fmpy setReal(4) + getReal(2):           {over['set4_get2'] * 1e6:8.1f} us")
    print(f"   ctrl.doStep - its solve_time:           {np.median(gap) * 1e6:8.1f} us (worst {max(gap) * 1e6:.1f})")
    sw, nd, ip = rows[0][1], rows[2][1], rows[5][1]
    print(f"   swept rows' share of ctrl.doStep:      {(sw['median'] - nd['median']) * 1e6:8.1f} us median, "
          f"{(sw['max'] - nd['max']) * 1e3:.3f} ms worst")
    statuses = sorted({s["status"] for r in runs["swept"] for s in r["steps"]})
    ipopt_bad = sum(s["status"] != pc.STATUS_SOLVED for s in runs["ipopt"][0]["steps"])
    print(f"   FMU statuses seen: {statuses}; IPOPT non-solved steps: {ipopt_bad}")
    med, worst = ip["median"] / sw["median"], ip["max"] / sw["max"]
    print(
        f"IPOPT / ctrl.doStep (swept rows on): median {med:.3g}x (target >= {MEDIAN_TARGET:g}: "
        f"{'met' if med >= MEDIAN_TARGET else 'missed'}), worst {worst:.3g}x (target >= {WORST_TARGET:g}: "
        f"{'met' if worst >= WORST_TARGET else 'missed'})"
    )
    med_n, worst_n = ip["median"] / nd["median"], ip["max"] / nd["max"]
    print(f"IPOPT / ctrl.doStep (swept rows off): median {med_n:.3g}x, worst {worst_n:.3g}x")
    print(f"load average after the run: {os.getloadavg()[0]:.2f}")
    if args.json_out:
        with open(args.json_out, "w") as fh:
            json.dump(runs, fh)
    return 0


if __name__ == "__main__":
    sys.exit(main())
