"""Benchmark arm_nmpc against its peer, CasADi + IPOPT, on the same OCPs in the same closed loop.

Usage (from the repository root, after `source scripts/venv.sh`; casadi is in scripts/requirements.txt)::

    $PY scripts/bench_peer.py                                  # all default scenarios, peer only
    $PY scripts/bench_peer.py --scenario A20Q15 --stop-time 30 --ours-json ours_A20Q15.json
    $PY scripts/bench_peer.py --scenario A20Q15 --scenario B20eps001 \
        --ours-cmd "cargo run --release --bin nmpc_loop -- --scenario {scenario} --stop-time {stop_time}"
    $PY scripts/bench_peer.py --json-out peer.json             # also write the peer's runs as JSON

Scenarios (all: paper arm, absolute convention, x0 straight up at rest, target straight down at rest,
obstacle (0.75, 0) r = 0.4, |u| <= 10 N m, |omega| <= 5 rad/s, dt = 0.1 s, forward Euler, R = diag(2, 1)):

    A20Q15      approach A, N = 20, Q = diag(15, 0, 15, 0)
    A30Q15      approach A, N = 30, Q = diag(15, 0, 15, 0)
    B20eps001   approach B, N = 20, eps = 0.01, Q = diag(15, 0, 15, 0)
    A20Q1       approach A, N = 20, Q = diag(1, 0, 1, 0)  (paper's weights; does not converge)
    B20eps001Q1 approach B, N = 20, eps = 0.01, Q = diag(1, 0, 1, 0)  (paper's weights)

`--integrator rk4` and `--no-warm-duals` change only the peer; give ours the same settings. The peer's
status is IPOPT's return_status mapped to ours: Solve_Succeeded 0; Solved_To_Acceptable_Level and
Maximum_Iterations_Exceeded 1; Infeasible_Problem_Detected and Restoration_Failed 2; anything else 3.

The default run is the first three. B20eps001 uses Q15 like the A scenarios, so that A and B differ only
in the terminal constraint; B20eps001Q1 is the paper's weights.

JSON schema of "ours" (what the Rust closed-loop binary prints on stdout, or writes to --ours-json)::

    {
      "scenario": "A20Q15",            optional; when present it must equal --scenario
      "steps": [                       one entry per control step, in time order, t = 0, dt, 2 dt, ...
        {
          "t": 0.0,                    step time [s]
          "x": [th1, w1, th2, w2],     measured state at t, angles unwrapped [rad, rad/s]
          "u": [u1, u2],               input applied over [t, t + dt) [N m]
          "status": 0,                 0 solved, 1 inexact / iteration limit, 2 infeasible, 3 failure
          "solve_time": 0.0012,        wall time of the OCP solve only [s]
          "iterations": 7,             SQP iterations
          "cost": 3685.3               OCP objective J at the returned solution
        }, ...
      ]
    }

Other keys are ignored. Both runs are measured by the same code: convergence and closed-loop cost from
the recorded x and u, minimum clearance by replaying each recorded step (x_k, u_k) on this script's
accurate plant (DOP853, rtol 1e-10, clearance sampled every 1 ms), so the Rust plant is not trusted
blindly. In `--ours-cmd`, `{scenario}` and `{stop_time}` are replaced; stdout must be the JSON alone
(cargo's own messages go to stderr).
"""

import argparse
import json
import os
import shlex
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import peer_casadi as pc  # noqa: E402

Q15 = (15.0, 0.0, 15.0, 0.0)
Q1 = (1.0, 0.0, 1.0, 0.0)
SCENARIOS = {
    "A20Q15": {"approach": "A", "N": 20, "q": Q15},
    "A30Q15": {"approach": "A", "N": 30, "q": Q15},
    "B20eps001": {"approach": "B", "N": 20, "eps": 0.01, "q": Q15},
    "A20Q1": {"approach": "A", "N": 20, "q": Q1},
    "B20eps001Q1": {"approach": "B", "N": 20, "eps": 0.01, "q": Q1},
}
DEFAULT_SCENARIOS = ("A20Q15", "A30Q15", "B20eps001")


def build_scenario(name, warm_start_duals=True, integrator="euler"):
    """The peer's setup for a named scenario."""
    if name not in SCENARIOS:
        raise ValueError(f"scenario must be one of {sorted(SCENARIOS)}, was {name!r}")
    return pc.build_ocp(
        r=(2.0, 1.0), integrator=integrator, warm_start_duals=warm_start_duals, **SCENARIOS[name]
    )


def run_peer(name, stop_time, warm_start_duals=True, integrator="euler"):
    """Closed loop of the peer on a scenario: (setup, run dict, summary dict)."""
    setup = build_scenario(name, warm_start_duals, integrator)
    run = pc.closed_loop(setup, pc.default_x0(setup["convention"]), stop_time)
    return setup, run, add_step_extremes(pc.summarize(run["steps"], setup, run["x_final"]), run["steps"])


def load_ours(text, name, source):
    """Parse and check our JSON; returns the list of steps."""
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"ours JSON from {source} does not parse: {exc}") from exc
    if data.get("scenario", name) != name:
        raise ValueError(f"ours JSON scenario must be {name!r}, was {data['scenario']!r}")
    steps = data.get("steps")
    if not isinstance(steps, list) or not steps:
        raise ValueError(f"ours JSON from {source} needs a non-empty 'steps' list")
    for i, s in enumerate(steps):
        for key in ("t", "x", "u", "status", "solve_time", "iterations", "cost"):
            if key not in s:
                raise ValueError(f"ours JSON step {i} lacks field {key!r}")
        if len(s["x"]) != 4 or len(s["u"]) != 2:
            raise ValueError(f"ours JSON step {i}: x must have 4 and u 2 entries")
    return steps


def ours_steps(args, name):
    """Our steps for a scenario from --ours-json or --ours-cmd, or None."""
    if args.ours_json:
        with open(args.ours_json) as fh:
            return load_ours(fh.read(), name, args.ours_json)
    if args.ours_cmd:
        cmd = args.ours_cmd.format(scenario=name, stop_time=args.stop_time)
        out = subprocess.run(shlex.split(cmd), capture_output=True, text=True)
        if out.returncode != 0:
            raise RuntimeError(f"ours command failed ({out.returncode}): {cmd}\n{out.stderr[-2000:]}")
        return load_ours(out.stdout, name, cmd)
    return None


def add_step_extremes(summary, steps):
    """Add the cold first step's time and the worst warm step's (time, t) to a summary."""
    summary["solve_time_cold"] = float(steps[0]["solve_time"])
    warm = max(steps[1:], key=lambda s: s["solve_time"], default=None)
    summary["solve_time_worst_warm"] = None if warm is None else float(warm["solve_time"])
    summary["worst_warm_t"] = None if warm is None else float(warm["t"])
    return summary


def _num(v, scale):
    return "-" if v is None else f"{v * scale:.4g}"


def _fmt_conv(s):
    return f"yes, t = {s['converged_at']:.1f} s" if s["converged"] else f"no (final |e| {s['final_error']:.3f})"


def report(name, peer, ours=None):
    """Text table of one scenario: peer, ours, peer/ours."""
    # (label, key, scale, show the ratio peer/ours)
    rows = [
        ("solve time median [ms]", "solve_time_median", 1e3, True),
        ("solve time p95 [ms]", "solve_time_p95", 1e3, True),
        ("solve time max [ms]", "solve_time_max", 1e3, True),
        ("cold first step [ms]", "solve_time_cold", 1e3, True),
        ("worst warm step [ms]", "solve_time_worst_warm", 1e3, True),
        ("solve time total [s]", "solve_time_total", 1.0, True),
        ("swing t<5s median [ms]", "solve_time_median_swing", 1e3, True),
        ("swing t<5s p95 [ms]", "solve_time_p95_swing", 1e3, True),
        ("status != 0: median [ms]", "solve_time_not_solved_median", 1e3, True),
        ("status != 0: max [ms]", "solve_time_not_solved_max", 1e3, True),
        ("iterations median", "iterations_median", 1.0, False),
        ("iterations max", "iterations_max", 1.0, False),
        ("closed-loop cost", "closed_loop_cost", 1.0, True),
        ("min clearance [m]", "min_clearance", 1.0, False),
        ("failed solves (status != 0)", "failed", 1.0, False),
    ]
    head = f"{'':30}{'peer (CasADi+IPOPT)':>22}"
    if ours:
        head += f"{'ours':>22}{'peer/ours':>12}"
    lines = [f"== {name}: {SCENARIOS[name]} ({peer['steps']} steps)", head]
    for label, key, scale, with_ratio in rows:
        line = f"{label:30}{_num(peer[key], scale):>22}"
        if ours:
            ok = with_ratio and peer[key] is not None and ours[key]
            ratio = f"{peer[key] / ours[key]:.3g}" if ok else ""
            line += f"{_num(ours[key], scale):>22}{ratio:>12}"
        lines.append(line)
    line = f"{'converged (|e| < 0.05)':30}{_fmt_conv(peer):>22}"
    if ours:
        line += f"{_fmt_conv(ours):>22}"
    lines.append(line)
    if ours and ours["solve_time_worst_warm"] is not None:
        lines.append(
            f"{'ours worst warm / peer median':30}{ours['solve_time_worst_warm'] / peer['solve_time_median']:>22.3g}"
            f"   (t = {ours['worst_warm_t']:.1f} s; goal <= 1; ours cold {ours['solve_time_cold'] * 1e3:.3g} ms, goal <= 5)"
        )
    line = f"{'status counts 0/1/2/3':30}{'/'.join(str(peer['status_counts'][c]) for c in range(4)):>22}"
    if ours:
        line += f"{'/'.join(str(ours['status_counts'][c]) for c in range(4)):>22}"
    lines.append(line)
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", action="append", choices=sorted(SCENARIOS), help="repeatable")
    ap.add_argument("--stop-time", type=float, default=30.0, help="closed-loop duration [s]")
    ap.add_argument("--ours-json", help="JSON file of our closed loop (one scenario only)")
    ap.add_argument("--ours-cmd", help="command printing our JSON; {scenario}, {stop_time} replaced")
    ap.add_argument("--integrator", choices=("euler", "rk4"), default="euler")
    ap.add_argument(
        "--no-warm-duals", action="store_true", help="IPOPT without warm_start_init_point (primal shift only)"
    )
    ap.add_argument("--json-out", help="write the peer's runs and summaries to this JSON file")
    args = ap.parse_args(argv)
    names = args.scenario or list(DEFAULT_SCENARIOS)
    if args.ours_json and len(names) != 1:
        ap.error("--ours-json takes exactly one --scenario")
    if args.ours_json and args.ours_cmd:
        ap.error("give --ours-json or --ours-cmd, not both")
    dump = {}
    print(f"load average before the run: {os.getloadavg()[0]:.2f} (2-core machine; timings are wall time)")
    for name in names:
        # ours first: a bad JSON fails before the peer's run, and the two never share the CPU
        steps = ours_steps(args, name)
        setup, run, peer = run_peer(name, args.stop_time, not args.no_warm_duals, args.integrator)
        ours = None
        if steps:
            kept = [s for s in steps if s["t"] < args.stop_time - 1e-9]
            if len(kept) != len(run["steps"]):
                print(f"   note: ours has {len(kept)} steps before {args.stop_time} s, peer {len(run['steps'])}")
            ours = add_step_extremes(pc.summarize(kept, setup), kept)
        print(report(name, peer, ours), flush=True)
        bad = [s for s in run["steps"] if s["status"] != pc.STATUS_SOLVED]
        for s in bad[:10]:
            print(
                f"   peer t = {s['t']:.1f} s: {s['ipopt_status']}, {s['iterations']} it, "
                f"{s['solve_time'] * 1e3:.1f} ms"
            )
        if len(bad) > 10:
            print(f"   ... {len(bad) - 10} more non-solved steps")
        dump[name] = {"summary": peer, **run}
    if args.json_out:
        with open(args.json_out, "w") as fh:
            json.dump(dump, fh)
    return 0


if __name__ == "__main__":
    sys.exit(main())
