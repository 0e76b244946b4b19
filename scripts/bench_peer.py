"""Benchmark arm_nmpc against its peers, CasADi + IPOPT and acados, on the same OCPs in the same closed loop.

Usage (from the repository root, after `source scripts/venv.sh`, which installs casadi and acados)::

    $PY scripts/bench_peer.py                                  # all default scenarios, peers only
    $PY scripts/bench_peer.py --scenario A20Q15 --stop-time 30 --ours-json ours_A20Q15.json
    cargo build --release --bin nmpc_loop && $PY scripts/bench_peer.py --rounds 3 \
        --ours-cmd "target/release/nmpc_loop --scenario {scenario} --stop-time {stop_time}" \
        --ours-rti-cmd "target/release/nmpc_loop --scenario {scenario} --stop-time {stop_time} --mode rti"
    $PY scripts/bench_peer.py --peer ipopt --json-out peer.json  # IPOPT only; runs as JSON

Peers (``--peer``, repeatable; default all): ``ipopt`` (peer_casadi.py: exact Hessian, MUMPS, primal
and dual warm start), ``acados_sqp_exact``, ``acados_sqp_gn``, ``acados_rti`` (peer_acados.py: the
same OCP in acados over HPIPM; SQP with the exact Hessian or Gauss-Newton, and the real-time
iteration). The settings of each, tolerances and iteration limits included, are printed first. Per
scenario the runners go in turn (ours, IPOPT, the acados variants, ours RTI), ``--rounds`` times, so
load hits all alike; each timing is the median over the rounds. The tables give median, p95, worst,
cold first step and worst warm step, the loop's outcome and failed steps, then the ratios to ours
(acados RTI to ours RTI when ``--ours-rti-cmd`` is given), then each peer's non-solved steps.
acados' generated code is built under ``target/acados`` (``--acados-build-dir``).

Scenarios (all: paper arm, absolute convention, x0 straight up at rest, target straight down at rest,
obstacle (0.75, 0) r = 0.4, |u| <= 10 N m, |omega| <= 5 rad/s, dt = 0.1 s, forward Euler, R = diag(2, 1)):

    A20Q15      approach A, N = 20, Q = diag(15, 0, 15, 0)
    A30Q15      approach A, N = 30, Q = diag(15, 0, 15, 0)
    B20eps001   approach B, N = 20, eps = 0.01, Q = diag(15, 0, 15, 0)
    A20Q1       approach A, N = 20, Q = diag(1, 0, 1, 0)  (paper's weights; does not converge)
    B20eps001Q1 approach B, N = 20, eps = 0.01, Q = diag(1, 0, 1, 0)  (paper's weights)

`--integrator rk4` changes the peers (give ours the same settings), `--no-warm-duals` IPOPT only.
IPOPT's return_status maps to ours: Solve_Succeeded 0; Solved_To_Acceptable_Level and
Maximum_Iterations_Exceeded 1; Infeasible_Problem_Detected and Restoration_Failed 2; anything else 3.
acados' return code: success 0, maximum iterations or minimum step 1, NaN or QP failure 3.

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
import contextlib
import ctypes
import json
import os
import shlex
import subprocess
import sys

import casadi as ca
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import peer_acados as pa  # noqa: E402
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
    return setup, run, pc.summarize(run["steps"], setup, run["x_final"])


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


def ours_steps(args, name, cmd_template=None):
    """Our steps for a scenario from --ours-json or a command (default --ours-cmd), or None."""
    cmd_template = cmd_template or args.ours_cmd
    if args.ours_json and cmd_template == args.ours_cmd:
        with open(args.ours_json) as fh:
            return load_ours(fh.read(), name, args.ours_json)
    if cmd_template:
        cmd = cmd_template.format(scenario=name, stop_time=args.stop_time)
        out = subprocess.run(shlex.split(cmd), capture_output=True, text=True)
        if out.returncode != 0:
            raise RuntimeError(f"ours command failed ({out.returncode}): {cmd}\n{out.stderr[-2000:]}")
        return load_ours(out.stdout, name, cmd)
    return None


# --------------------------------------------------------------------------- runners


class Runner:
    """One solver in the benchmark's cycle: ``prepare`` builds it once per scenario (untimed), ``run``
    is one closed loop returning peer_casadi's run dict ({"steps", "x_final", ...})."""

    name = ""
    label = ""
    # the ratio row of this runner divides by this runner's numbers
    baseline = "ours"

    def prepare(self, setup):
        return None

    def run(self, setup, state, stop_time):
        raise NotImplementedError


class OursRunner(Runner):
    """Our closed loop from a JSON file or a command (its own solve-time measurement)."""

    def __init__(self, name, label, args, cmd):
        self.name, self.label, self.args, self.cmd = name, label, args, cmd
        self.baseline = name

    def run(self, setup, state, stop_time):
        steps = ours_steps(self.args, setup["scenario"], self.cmd)
        kept = [s for s in steps if s["t"] < stop_time - 1e-9]
        return {"steps": kept, "x_final": None}


class IpoptRunner(Runner):
    """peer_casadi's closed loop (the setup says whether the duals are warm-started)."""

    name, label = "ipopt", "IPOPT"

    def run(self, setup, state, stop_time):
        return pc.closed_loop(setup, pc.default_x0(setup["convention"]), stop_time)


class AcadosRunner(Runner):
    """peer_acados' closed loop of one variant, its solver generated and compiled in ``prepare``."""

    def __init__(self, variant, build_dir):
        self.variant, self.build_dir = variant, build_dir
        self.name = f"acados_{variant}"
        self.label = pa.LABELS[variant]
        if variant == "rti":
            self.baseline = "ours_rti"

    def prepare(self, setup):
        with quiet_c_stdout():
            return pa.build_solver(setup, self.variant, self.build_dir)

    def run(self, setup, state, stop_time):
        with quiet_c_stdout():
            return pa.closed_loop(setup, state, pc.default_x0(setup["convention"]), stop_time)


@contextlib.contextmanager
def quiet_c_stdout():
    """Send what C code prints on stdout (acados' "maximum iterations reached", its build) to
    /dev/null, so the tables stay readable; the outcome is in each step's status."""
    libc = ctypes.CDLL(None)
    sys.stdout.flush()
    libc.fflush(None)
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    try:
        yield
    finally:
        sys.stdout.flush()
        libc.fflush(None)
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


# --------------------------------------------------------------------------- metrics and report

TIMING_KEYS = (
    "solve_time_median",
    "solve_time_p95",
    "solve_time_max",
    "solve_time_first",
    "solve_time_max_warm",
    "solve_time_total",
    "solve_time_median_swing",
    "solve_time_p95_swing",
    "solve_time_not_solved_median",
    "solve_time_not_solved_max",
)


def summarize(steps, setup, x_final=None):
    """peer_casadi.summarize plus the cold first step and the worst warm step."""
    out = pc.summarize(steps, setup, x_final)
    out["solve_time_first"] = float(steps[0]["solve_time"])
    warm = max(steps[1:], key=lambda s: s["solve_time"], default=None)
    out["solve_time_max_warm"] = None if warm is None else float(warm["solve_time"])
    out["worst_warm_t"] = None if warm is None else float(warm["t"])
    return out


def combine(summaries):
    """One summary of repeated runs: each timing the median over the runs, the rest from the first
    (the closed loops are deterministic; a differing outcome is reported)."""
    out = dict(summaries[0])
    for key in TIMING_KEYS:
        vals = [s[key] for s in summaries if s[key] is not None]
        out[key] = float(np.median(vals)) if vals else None
    out["rounds"] = len(summaries)
    out["outcome_differs"] = any(
        (s["converged_at"], s["status_counts"], round(s["closed_loop_cost"], 6))
        != (out["converged_at"], out["status_counts"], round(out["closed_loop_cost"], 6))
        for s in summaries[1:]
    )
    return out


def _num(v, scale):
    return "-" if v is None else f"{v * scale:.4g}"


def _fmt_conv(s):
    return f"yes, {s['converged_at']:.1f} s" if s["converged"] else f"no (|e| {s['final_error']:.3f})"


# (label, key, scale, show the ratio to the baseline)
ROWS = (
    ("solve time median [ms]", "solve_time_median", 1e3, True),
    ("solve time p95 [ms]", "solve_time_p95", 1e3, True),
    ("solve time max (worst) [ms]", "solve_time_max", 1e3, True),
    ("cold first step [ms]", "solve_time_first", 1e3, True),
    ("worst warm step [ms]", "solve_time_max_warm", 1e3, True),
    ("solve time total [s]", "solve_time_total", 1.0, True),
    ("swing t<5s median [ms]", "solve_time_median_swing", 1e3, True),
    ("swing t<5s p95 [ms]", "solve_time_p95_swing", 1e3, True),
    ("status != 0: median [ms]", "solve_time_not_solved_median", 1e3, True),
    ("status != 0: max [ms]", "solve_time_not_solved_max", 1e3, True),
    ("iterations median", "iterations_median", 1.0, False),
    ("iterations max", "iterations_max", 1.0, False),
    ("closed-loop cost", "closed_loop_cost", 1.0, True),
    ("min clearance [m]", "min_clearance", 1.0, False),
    ("failed steps (status != 0)", "failed", 1.0, False),
)
W = 19


def report(name, results, runners):
    """Text tables of one scenario: every runner's numbers, then each one's ratio to its baseline
    (ours; acados RTI to ours in RTI mode when that was run, else to ours)."""
    cols = [r for r in runners if r.name in results]
    lines = [f"== {name}: {SCENARIOS[name]} ({results[cols[0].name]['steps']} steps)"]
    lines.append(f"{'':30}" + "".join(f"{r.label:>{W}}" for r in cols))
    for label, key, scale, _ in ROWS:
        lines.append(f"{label:30}" + "".join(f"{_num(results[r.name][key], scale):>{W}}" for r in cols))
    lines.append(f"{'converged (|e| < 0.05)':30}" + "".join(f"{_fmt_conv(results[r.name]):>{W}}" for r in cols))
    lines.append(
        f"{'status counts 0/1/2/3':30}"
        + "".join(f"{'/'.join(str(results[r.name]['status_counts'][c]) for c in range(4)):>{W}}" for r in cols)
    )
    base = {r.name: r.baseline if r.baseline in results else "ours" for r in cols}
    ratios = [r for r in cols if base[r.name] in results and r.name != r.baseline]
    if ratios:
        lines.append(f"{'ratio to baseline':30}" + "".join(f"{r.label + '/' + base[r.name]:>{W + 8}}" for r in ratios))
        for label, key, _, with_ratio in ROWS:
            if not with_ratio:
                continue
            cells = []
            for r in ratios:
                a, b = results[r.name][key], results[base[r.name]][key]
                cells.append(f"{a / b:.3g}" if a is not None and b else "-")
            lines.append(f"{label:30}" + "".join(f"{c:>{W + 8}}" for c in cells))
    ours, ipopt = results.get("ours"), results.get("ipopt")
    if ours and ipopt and ours["solve_time_max_warm"] is not None:
        lines.append(
            f"{'ours worst warm / IPOPT median':30}{ours['solve_time_max_warm'] / ipopt['solve_time_median']:>{W}.3g}"
            f"   (t = {ours['worst_warm_t']:.1f} s; goal <= 1; ours cold {ours['solve_time_first'] * 1e3:.3g} ms, "
            "goal <= 5)"
        )
    for r in cols:
        if results[r.name].get("outcome_differs"):
            lines.append(f"   note: {r.label}'s closed loop differed between rounds (first round shown)")
    return "\n".join(lines)


def failed_steps(label, steps, limit=10):
    """One line per non-solved step (the first ``limit``)."""
    bad = [s for s in steps if s["status"] != pc.STATUS_SOLVED]
    lines = []
    for s in bad[:limit]:
        why = s.get("ipopt_status") or s.get("acados_status") or f"status {s['status']}"
        lines.append(
            f"   {label} t = {s['t']:.1f} s: {why}, {s['iterations']} it, {s['solve_time'] * 1e3:.1f} ms"
        )
    if len(bad) > limit:
        lines.append(f"   ... {len(bad) - limit} more non-solved steps of {label}")
    return lines


def settings_text(runners, warm_duals=True):
    """What each solver ran with (printed before the tables)."""
    names = {r.name for r in runners}
    lines = []
    if "ipopt" in names:
        o = pc.IPOPT_OPTIONS
        lines.append(
            f"IPOPT: CasADi {ca.__version__}, exact Hessian, MUMPS, tol {o['ipopt.tol']:g}, max_iter "
            f"{o['ipopt.max_iter']}, "
            + ("warm start of primal and duals (peer_casadi.IPOPT_WARM_START_OPTIONS)" if warm_duals else "primal shift only")
        )
    acados = [r for r in runners if isinstance(r, AcadosRunner)]
    if acados:
        o = pa.OPTIONS
        lines.append(
            f"acados ({pa.__name__}): QP {o['qp_solver']} (cond_N = N, no condensing), HPIPM mode "
            f"{o['hpipm_mode']}, qp_solver_iter_max {o['qp_solver_iter_max']}, globalization "
            f"{o['globalization']}, nlp_solver_max_iter {o['nlp_solver_max_iter']}, tolerances stat/eq/ineq/comp "
            f"{o['nlp_solver_tol_stat']:g}/{o['nlp_solver_tol_eq']:g}/{o['nlp_solver_tol_ineq']:g}/"
            f"{o['nlp_solver_tol_comp']:g}; status 1 = max_iter or min_step, 3 = NaN or QP failure"
        )
        for r in acados:
            extra = pa.VARIANTS[r.variant]
            note = " (one iteration a step; the cold first step iterates to the tolerances)" if r.variant == "rti" else ""
            lines.append(f"   {r.label}: {extra}{note}")
    return "\n".join(lines)


def make_runners(args):
    """The cycle of one round, in run order."""
    runners = []
    if args.ours_json or args.ours_cmd:
        runners.append(OursRunner("ours", "ours", args, args.ours_cmd))
    for peer in args.peer:
        if peer == "ipopt":
            runners.append(IpoptRunner())
        else:
            runners.append(AcadosRunner(peer.removeprefix("acados_"), args.acados_build_dir))
    if args.ours_rti_cmd:
        runners.append(OursRunner("ours_rti", "ours RTI", args, args.ours_rti_cmd))
    return runners


def run_scenario(name, args, runners):
    """All runners on one scenario, alternating over the rounds: {runner name: (summary, runs)}."""
    setup = build_scenario(name, not args.no_warm_duals, args.integrator)
    setup["scenario"] = name
    states = {r.name: r.prepare(setup) for r in runners}
    runs = {r.name: [] for r in runners}
    for _ in range(args.rounds):
        for r in runners:
            runs[r.name].append(r.run(setup, states[r.name], args.stop_time))
    n_peer = None
    out = {}
    for r in runners:
        first = runs[r.name][0]
        if n_peer is not None and len(first["steps"]) != n_peer:
            print(f"   note: {r.label} has {len(first['steps'])} steps before {args.stop_time} s, others {n_peer}")
        n_peer = n_peer or len(first["steps"])
        out[r.name] = (combine([summarize(run["steps"], setup, run["x_final"]) for run in runs[r.name]]), runs[r.name])
    return out


PEERS = ("ipopt",) + tuple(f"acados_{v}" for v in pa.VARIANTS)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", action="append", choices=sorted(SCENARIOS), help="repeatable")
    ap.add_argument("--stop-time", type=float, default=30.0, help="closed-loop duration [s]")
    ap.add_argument("--ours-json", help="JSON file of our closed loop (one scenario only)")
    ap.add_argument("--ours-cmd", help="command printing our JSON; {scenario}, {stop_time} replaced")
    ap.add_argument("--ours-rti-cmd", help="the same for our real-time iteration (baseline of acados RTI)")
    ap.add_argument(
        "--peer", action="append", choices=PEERS, help=f"repeatable; default all: {', '.join(PEERS)}"
    )
    ap.add_argument("--rounds", type=int, default=1, help="cycles of all runners per scenario (alternating)")
    ap.add_argument(
        "--hpipm-mode",
        choices=("BALANCE", "SPEED", "SPEED_ABS", "ROBUST"),
        default="BALANCE",
        help="HPIPM's mode in acados",
    )
    ap.add_argument("--acados-build-dir", default=str(pa.DEFAULT_BUILD_DIR), help="acados' generated code")
    ap.add_argument("--integrator", choices=("euler", "rk4"), default="euler")
    ap.add_argument(
        "--no-warm-duals", action="store_true", help="IPOPT without warm_start_init_point (primal shift only)"
    )
    ap.add_argument("--json-out", help="write every runner's runs and summaries to this JSON file")
    args = ap.parse_args(argv)
    names = args.scenario or list(DEFAULT_SCENARIOS)
    args.peer = args.peer or list(PEERS)
    if args.ours_json and len(names) != 1:
        ap.error("--ours-json takes exactly one --scenario")
    if args.ours_json and args.ours_cmd:
        ap.error("give --ours-json or --ours-cmd, not both")
    if args.rounds < 1:
        ap.error("--rounds must be >= 1")
    if args.no_warm_duals and any(p.startswith("acados") for p in args.peer):
        print("note: --no-warm-duals changes IPOPT only")
    pa.OPTIONS["hpipm_mode"] = args.hpipm_mode
    runners = make_runners(args)
    dump = {}
    print(f"load average before the run: {os.getloadavg()[0]:.2f} (2-core machine; timings are wall time)")
    print(settings_text(runners, not args.no_warm_duals))
    print(
        f"run order per round: {', '.join(r.label for r in runners)}; {args.rounds} round(s), each timing "
        "the median over the rounds"
    )
    for name in names:
        out = run_scenario(name, args, runners)
        results = {k: v[0] for k, v in out.items()}
        print(report(name, results, runners), flush=True)
        for r in runners:
            if r.name.startswith("ours"):
                continue
            for line in failed_steps(r.label, out[r.name][1][0]["steps"]):
                print(line)
        dump[name] = {k: {"summary": v[0], "runs": v[1]} for k, v in out.items() if not k.startswith("ours")}
    print(f"load average after the run: {os.getloadavg()[0]:.2f}")
    if args.json_out:
        with open(args.json_out, "w") as fh:
            json.dump(dump, fh)
    return 0


if __name__ == "__main__":
    sys.exit(main())
