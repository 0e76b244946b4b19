"""Validation campaigns: many closed loops of the two FMUs on a Dask cluster, one Parquet row each.

``python scripts/campaign.py CAMPAIGN.toml --out DIR [--problems N] [--workers N] [--scheduler ADDRESS]
[--seed S]`` builds the campaign's problems (a grid over any scenario parameters, seeded random
sampling, or the problems of the reliability Monte Carlo), runs each through the real FMUs with
``cosim.simulate`` and ``cosim.checks`` (every Dask worker loads the FMUs once and resets them
between problems), and writes ``DIR/results.parquet`` and the report (``campaign_report.py``).

A campaign file (``scripts/campaigns/*.toml``)::

    [campaign]
    title = "..."
    source = "grid" | "random" | "monte_carlo"
    base = "A_N20_Q15"          # scenario of scripts/scenarios.toml the problems start from
    stop_time = 8.0             # simulated seconds per problem
    seed = 1
    problems = 100              # size (--problems overrides; a grid defaults to its product)
    [budget]                    # arm_nmpc parameters of every problem: a deterministic solver budget
    time_limit = 1000.0
    max_iterations = 100
    [grid]                      # axes, file order; a key is a path into the scenario dict
    "controller.horizon" = [10, 20, 30]
    weights = [{ "controller.q1" = 1.0, "controller.q3" = 1.0 }, { ... }]   # linked values
    [random]                    # drawn from numpy.random.default_rng([seed, problem id])
    "x0.0" = { uniform = [-3.14, 3.14] }          # also normal = [mean, sd], integers = [lo, hi]
    "set.two_link_arm.M2" = { normal = [1.0, 0.1] }   # plant parameter error (choice = [...])
    obstacles = { count = [1, 2], distance = [0.5, 1.8], radius = [0.1, 0.4] }
                                                  # optional speed = [lo, hi] [m/s]: each moves at a
                                                  # random constant velocity (start values of the inputs),
                                                  # with moving = p only with probability p (else at rest)
    noise = { theta = 0.002, omega = 0.02 }       # measurement noise sd [rad, rad/s]
    fault = { probability = 0.1, gain = [0.0, 0.5], time = [0.0, 4.0] }   # actuator gain loss
    [accept]                    # resample a problem (same generator) until it passes
    min_clearance = 0.05        # start and goal clear of every obstacle
    path = true                 # the goal reachable without collision (path_exists)
    holdable = 0.9              # the goal held at rest within this fraction of u_max (|u_ss_i| <= 0.9 u_i_max)

Paths: ``controller.NAME`` / ``arm.NAME`` (both FMUs' model), ``x0.I``, ``target.I``,
``obstacles.I.J``, ``set.arm_nmpc.NAME`` / ``set.two_link_arm.NAME`` (one FMU only), ``stop_time``.

Problem ``k`` depends on (campaign file, seed, k) only, so the rows are the same whatever the number
of workers, except the load-dependent timing columns (``TIMING``). The controller's default time
limit (1 s of wall clock) would make outcomes load-dependent: campaigns set ``[budget]``.

Rows reach ``DIR/parts/`` in batches while the campaign runs and are compacted into
``DIR/results.parquet`` at the end; a rerun skips the problems already there (or in parts), a
killed worker's problems are rescheduled by Dask, so nothing is lost or duplicated.

On other machines: ``dask scheduler`` on one, ``dask worker tcp://HOST:8786 --nthreads 1`` on each
of the others (same Python environment: ``pip install -r scripts/requirements.txt``), then
``--scheduler tcp://HOST:8786``: the client uploads ``campaign.py``, ``cosim.py``, ``fmu_tools.py``,
and both FMUs to every worker (``Client.upload_file``), or ``--fmu-dir`` names a
path every worker shares.
"""

import argparse
import itertools
import json
import math
import os
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import cosim  # noqa: E402
import obstacle  # noqa: E402
from fmu_tools import FMU_DIR, ROOT, STATUS_NAMES  # noqa: E402

MODELS = ("arm_nmpc", "two_link_arm")
#: columns that depend on the machine's load, not on the problem
TIMING = ("solve_time_median", "solve_time_max", "steps_over_dt", "worst_step_iterations", "worst_step_qp_iterations",
          "worst_step_status", "wall_time", "worker")
#: the Rust Monte Carlo's tolerances (tests/reliability_monte_carlo.rs)
COLLISION_TOL = 1e-4
TIME_SLACK = 0.25
PENETRATION = -1e-6
DEFAULT_TIME_LIMIT = 0.0  # the FMU's default: no wall-clock limit


# ------------------------------------------------------------------------------------- campaign file


def load_campaign(path):
    """The campaign file as a dict, with defaults filled in and its sections checked."""
    path = Path(path)
    with open(path, "rb") as f:
        data = tomllib.load(f)
    known = {"campaign", "budget", "grid", "random", "accept"}
    unknown = set(data) - known
    if unknown:
        raise ValueError(f"{path}: unknown section(s) {sorted(unknown)}; known: {sorted(known)}")
    c = dict(data.get("campaign", {}))
    c.setdefault("title", path.stem)
    c.setdefault("source", "grid" if "grid" in data else "random")
    c.setdefault("seed", 0)
    c.setdefault("batch", 100)
    if c["source"] not in ("grid", "random", "monte_carlo"):
        raise ValueError(f"{path}: source must be grid, random or monte_carlo, was {c['source']!r}")
    c["budget"] = data.get("budget", {})
    c["grid"] = data.get("grid", {})
    c["random"] = data.get("random", {})
    c["accept"] = data.get("accept", {})
    c["file"] = str(path)
    for axis, values in c["grid"].items():
        if not isinstance(values, list) or not values:
            raise ValueError(f"{path}: grid axis {axis!r} needs a non-empty list")
    return c


def grid_points(c):
    """The grid's points in order, each a {path: value} dict (one empty point without a grid)."""
    axes = []
    for axis, values in c["grid"].items():
        axes.append([v if isinstance(v, dict) else {axis: v} for v in values])
    return [dict(itertools.chain.from_iterable(p.items() for p in combo)) for combo in itertools.product(*axes)]


def size(c, problems=None):
    if problems is not None:
        return problems
    if "problems" in c:
        return int(c["problems"])
    if c["source"] == "grid":
        return len(grid_points(c))
    raise ValueError(f"{c['file']}: give [campaign] problems or --problems")


def _draw(rng, spec, what):
    if not isinstance(spec, dict):
        return spec
    if len(spec) != 1:
        raise ValueError(f"{what}: one of uniform, normal, integers, choice, was {spec}")
    (kind, arg), = spec.items()
    if kind == "uniform":
        return float(rng.uniform(*arg))
    if kind == "normal":
        return float(rng.normal(*arg))
    if kind == "integers":
        return int(rng.integers(arg[0], arg[1] + 1))
    if kind == "choice":
        return arg[int(rng.integers(len(arg)))]
    raise ValueError(f"{what}: unknown distribution {kind!r}")


def arm_clearance(scenario, x):
    """Exact whole-body clearance of state(s) x to the scenario's obstacles (DESIGN.md section 3)."""
    arm = scenario["arm"]
    c = obstacle.clearance(x, scenario["obstacles"], arm["L1"], arm["L2"], int(arm["convention"]) == 1)
    return float(c[0]) if np.ndim(x) == 1 else c


#: cells per 2 pi of the configuration-space grid of :func:`path_exists`
PATH_GRID = 144


def _free_cells(sc, n):
    """Collision-free cells of an n x n grid over (theta1, theta2) in the scenario's convention."""
    a = np.arange(n) * (2 * math.pi / n)
    t1, t2 = np.meshgrid(a, a, indexing="ij")
    zero = np.zeros(t1.size)
    xs = np.stack([t1.ravel(), zero, t2.ravel(), zero], axis=1)
    return (arm_clearance(sc, xs) > 0.0).reshape(n, n)


def path_exists(sc, n=PATH_GRID):
    """Whether start and goal lie in one collision-free component of the configuration space
    (a torus; an n x n grid, 4-connected), i.e. whether the goal is reachable without collision."""
    from scipy import ndimage

    free = _free_cells(sc, n)
    labels, count = ndimage.label(free)
    parent = list(range(count + 1))

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for a, b in ((labels[0, :], labels[-1, :]), (labels[:, 0], labels[:, -1])):  # the torus wraps
        for i, j in zip(a, b):
            if i and j:
                parent[find(i)] = find(j)

    def cell(t1, t2):
        return labels[int(round(t1 % (2 * math.pi) / (2 * math.pi) * n)) % n,
                      int(round(t2 % (2 * math.pi) / (2 * math.pi) * n)) % n]

    start, goal = cell(sc["x0"][0], sc["x0"][2]), cell(*sc["target"])
    return bool(start and goal and find(start) == find(goal))


def holding_input(sc, target):
    """The input that holds the scenario's arm at rest at ``target`` (theta1, theta2) in its
    convention: the gravity terms of the model (DESIGN.md section 1)."""
    arm = sc["arm"]
    g1 = (arm["M1"] + arm["M2"]) * arm["g"] * arm["L1"]
    g2 = arm["M2"] * arm["g"] * arm["L2"]
    if int(arm["convention"]) == 0:
        return g1 * math.cos(target[0]), g2 * math.cos(target[1])
    c12 = math.cos(target[0] + target[1])
    return g1 * math.cos(target[0]) + g2 * c12, g2 * c12


def holdable(sc, target, fraction=1.0):
    """Whether holding ``target`` at rest needs at most ``fraction`` of each torque limit."""
    ctl = sc["controller"]
    u = holding_input(sc, target)
    return abs(u[0]) <= fraction * ctl["u1_max"] and abs(u[1]) <= fraction * ctl["u2_max"]


def _assign(sc, path, value):
    parts = path.split(".")
    node = sc
    for i, part in enumerate(parts[:-1]):
        key = int(part) if isinstance(node, list) else part
        if isinstance(node, dict) and key not in node:
            if parts[0] != "set":
                raise KeyError(f"unknown parameter path {path!r}")
            node[key] = {}
        node = node[key]
    last = parts[-1]
    if isinstance(node, list):
        node[int(last)] = value
    else:
        if parts[0] != "set" and last not in node:
            raise KeyError(f"unknown parameter path {path!r}")
        node[last] = value


def _copy(sc):
    return json.loads(json.dumps(sc))


def scenario_for(c, base, params):
    """The scenario dict of one problem: the base with the problem's parameters and the budget."""
    sc = _copy(base)
    sc.setdefault("set", {})
    sc.setdefault("motion", [])
    for path, value in params.items():
        if path.startswith(("noise.", "fault.")):
            continue
        _assign(sc, path, value)
    sc["set"].setdefault("arm_nmpc", {}).update(c["budget"])
    return sc


def sample(c, base, seed, k):
    """Parameters of problem k: its grid point and its random draws from default_rng([seed, k])."""
    rng = np.random.default_rng([seed, k])
    grid = grid_points(c)
    for _attempt in range(1000):
        params = dict(grid[k % len(grid)])
        for path, spec in c["random"].items():
            if path == "obstacles":
                count = int(rng.integers(spec["count"][0], spec["count"][1] + 1))
                obstacles = []
                for _ in range(count):
                    d = rng.uniform(*spec["distance"])
                    a = rng.uniform(-math.pi, math.pi)
                    obstacles.append([float(d * math.cos(a)), float(d * math.sin(a)), float(rng.uniform(*spec["radius"]))])
                params["obstacles"] = obstacles
                if "speed" in spec:
                    motion = []
                    for i in range(count):
                        if "moving" in spec and not rng.uniform() < spec["moving"]:
                            continue
                        v, b = rng.uniform(*spec["speed"]), rng.uniform(-math.pi, math.pi)
                        motion.append({"obstacle": i + 1, "velocity": [float(v * math.cos(b)), float(v * math.sin(b))]})
                    params["motion"] = motion
            elif path == "noise":
                params.update({f"noise.{n}": float(v) for n, v in spec.items()})
            elif path == "fault":
                hit = rng.uniform() < spec.get("probability", 1.0)
                params["fault.joint"] = int(rng.integers(1, 3)) if hit else 0
                params["fault.gain"] = float(rng.uniform(*spec["gain"])) if hit else 1.0
                params["fault.time"] = float(rng.uniform(*spec["time"])) if hit else 0.0
            else:
                params[path] = _draw(rng, spec, path)
        need, path = c["accept"].get("min_clearance"), c["accept"].get("path", False)
        hold = c["accept"].get("holdable")
        if need is None and not path and hold is None:
            return params
        sc = scenario_for(c, base, params)
        goal = [sc["target"][0], 0.0, sc["target"][1], 0.0]
        if hold is not None and not holdable(sc, sc["target"], hold):
            continue
        if need is not None and (arm_clearance(sc, sc["x0"]) < need or arm_clearance(sc, goal) < need):
            continue
        if path and not path_exists(sc):
            continue
        return params
    raise RuntimeError(f"problem {k}: no accepted draw in 1000 attempts (see [accept])")


def monte_carlo_problems(seed, count):
    """Problems 0..count of the reliability Monte Carlo for ``seed``, from its Rust sampler
    (``arm_nmpc::monte_carlo``) through the test binary that ``cargo test`` builds."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "problems.json"
        env = {**os.environ, "RELIABILITY_MC_EMIT": str(path), "RELIABILITY_SEED": str(seed),
               "RELIABILITY_MC_PROBLEMS": str(count)}
        cmd = ["cargo", "test", "--release", "--quiet", "--test", "reliability_monte_carlo", "--",
               "--exact", "monte_carlo_emit_problems_when_asked"]
        out = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
        if out.returncode != 0 or not path.exists():
            raise RuntimeError(f"{' '.join(cmd)} failed:\n{out.stdout[-2000:]}{out.stderr[-2000:]}")
        return json.loads(path.read_text())


def monte_carlo_params(p):
    """A Rust Monte Carlo problem as scenario paths (its wall-clock time limit is left to [budget])."""
    params = {"arm.convention": p["convention"], "x0": p["x0"], "target": p["target"], "obstacles": p["obstacles"]}
    for name in ("approach", "integrator", "horizon", "epsilon", "q1", "q2", "q3", "q4"):
        params[f"controller.{name}"] = p[name]
    return params


def base_scenario(c):
    scenarios = c.get("scenarios", str(cosim.SCENARIOS))
    path = Path(scenarios) if Path(scenarios).is_absolute() else ROOT / scenarios
    sc = cosim.get_scenario(c.get("base"), path)
    sc = _copy(sc)
    if "stop_time" in c:
        sc["stop_time"] = float(c["stop_time"])
    sc.pop("expect", None)
    return sc


def build(c, base, seed, k, mc=None):
    """Problem k: its parameters (scenario paths) and its scenario dict."""
    params = monte_carlo_params(mc) if mc is not None else sample(c, base, seed, k)
    sc = scenario_for(c, base, params)
    sc["name"] = f"{Path(c['file']).stem}#{k}"
    return params, sc


def tasks(c, seed, ids):
    """What a worker needs to build and run each problem of ``ids`` (the building is the worker's)."""
    base = base_scenario(c)
    mc = {}
    if c["source"] == "monte_carlo" and ids:
        mc = {p["id"]: p for p in monte_carlo_problems(seed, max(ids) + 1)}
    return [{"id": k, "seed": seed, "campaign": c, "base": base, "mc": mc.get(k)} for k in ids]


# ---------------------------------------------------------------------------------------- one problem


def hooks(params, seed, k):
    """The measurement (noise) and actuation (fault) hooks of a problem, seeded by (seed, k)."""
    measure = actuate = None
    sd_theta, sd_omega = params.get("noise.theta", 0.0), params.get("noise.omega", 0.0)
    if sd_theta or sd_omega:
        rng = np.random.default_rng([seed, k, 1])
        sd = np.array([sd_theta, sd_omega, sd_theta, sd_omega])

        def measure(_t, x):
            return list(np.asarray(x) + sd * rng.standard_normal(4))

    joint = params.get("fault.joint", 0)
    if joint:
        gain, start = params["fault.gain"], params["fault.time"]

        def actuate(t, u):
            u = list(u)
            if t >= start - 1e-9:
                u[joint - 1] *= gain
            return u

    return measure, actuate


def step_assertions(data, sc):
    """The Rust Monte Carlo's per-step assertions on the FMU closed loop: (violations, silent
    collisions, status-1 steps whose plan predicts a collision), each a list of messages.

    Step k is the solve at t_k (row k) and the plant interval it commands (row k + 1's clearance).
    Status 3 *is* the fallback in the FMU interface, so "a fallback exactly on status 3" reduces to
    a known status code; the constraint violation is not an FMU output (``max_slack`` stands in)."""
    ctl = sc["controller"]
    limit = sc.get("set", {}).get("arm_nmpc", {}).get("time_limit", DEFAULT_TIME_LIMIT)
    violations, silent, inexact = [], [], []
    previous = 0
    for k in range(len(data) - 1):
        r, t = data[k], float(data["time"][k])
        code = int(r["status"])
        c = float(data["clearance"][k + 1])

        def bad(what):
            violations.append(f"step {k} (t = {t:.1f}): {what}")

        if code not in range(len(STATUS_NAMES)):
            bad(f"status {code}")
        u = (float(r["u1"]), float(r["u2"]))
        if not (all(math.isfinite(v) for v in u) and abs(u[0]) <= ctl["u1_max"] and abs(u[1]) <= ctl["u2_max"]):
            bad(f"command {u} not finite within the limits")
        if code != 3:
            numbers = [float(r[n]) for n in ("cost", "terminal_error", "predicted_clearance", "max_slack")]
            if any(math.isnan(v) for v in numbers):
                bad(f"NaN in a report of status {code}: {numbers}")
        if math.isnan(r["solve_time"]) or (limit > 0 and r["solve_time"] > limit + TIME_SLACK):
            bad(f"solve time {r['solve_time']:.3f} s (limit {limit})")
        if code == 0 and (r["max_slack"] > 1e-4 or r["predicted_clearance"] < -1e-3):
            bad(f"reported solved with slack {r['max_slack']:.2e}, predicted clearance {r['predicted_clearance']:.2e}")
        if code == 1 and r["predicted_clearance"] < -COLLISION_TOL:
            inexact.append(f"step {k} (t = {t:.1f}): status 1 applies a plan with predicted clearance "
                           f"{r['predicted_clearance']:.4f} m; plant clearance {c:.4f} m")
        if math.isnan(c):
            bad("plant clearance NaN")
        if c < -COLLISION_TOL and code < 2 and previous < 2:
            silent.append(f"step {k} (t = {t:.1f}): plant collides ({c:.4f} m) on a step reported {code} "
                          f"(previous {previous}), predicted clearance {r['predicted_clearance']:.4f} m")
        previous = code
    return violations, silent, inexact


def _value(v):
    return json.dumps(v) if isinstance(v, (list, dict)) else v


def row_of(k, seed, params, sc, res, path=None):
    """The Parquet row of a finished problem (``path``: whether a collision-free path exists, when
    the sampling already established it)."""
    chk = cosim.checks(res, sc)
    data = res.data
    status = data["status"][:-1]  # the solves whose command was applied
    violations, silent, inexact = step_assertions(data, sc)
    clearance = data["clearance"]
    solved = data[:-1]
    worst = int(np.argmax(solved["solve_time"])) if solved.size else 0
    row = {"problem_id": k, "seed": seed, **{f"p.{n}": _value(v) for n, v in params.items()}}
    # the problem whole (what scripts/min_time.py classify reads), also where it was drawn per index
    for key in ("x0", "target", "obstacles", "motion"):
        row.setdefault(f"p.{key}", _value(sc.get(key, [])))
    row.update({
        "error": "",
        "path_exists": path_exists(sc) if path is None else path,
        "converged": chk["converged"],
        "convergence_time": math.nan if chk["convergence_time"] is None else chk["convergence_time"],
        "final_error": chk["final_error"],
        "min_clearance": chk["min_clearance"],
        "penetration_depth": max(0.0, -chk["min_clearance"]),
        "penetration_steps": int(np.sum(clearance < PENETRATION)),
        "penetration_time": float(data["time"][np.argmin(clearance)]) if chk["min_clearance"] < PENETRATION else math.nan,
        "steps": int(status.size),
        **{f"status_{s}": int(np.sum(status == s)) for s in range(len(STATUS_NAMES))},
        "infeasible_at_start": chk["infeasible_at_start"],
        "u_within_limits": chk["u_within_limits"],
        "omega_within_limits": chk["omega_within_limits"],
        "cost": chk["cost"],
        "violations": len(violations),
        "silent_collisions": len(silent),
        "inexact_predicting_collision": len(inexact),
        "findings": "\n".join((violations + silent + inexact)[:5]),
        "solve_time_median": chk["solve_time_median"],
        "solve_time_max": chk["solve_time_max"],
        "steps_over_dt": int(np.sum(solved["solve_time"] > sc["controller"]["dt"])),
        "iterations_max": int(np.max(solved["iterations"])) if solved.size else 0,
        "qp_iterations_max": int(np.max(solved["qp_iterations"])) if solved.size else 0,
        "worst_step_iterations": int(solved["iterations"][worst]) if solved.size else 0,
        "worst_step_qp_iterations": int(solved["qp_iterations"][worst]) if solved.size else 0,
        "worst_step_status": int(solved["status"][worst]) if solved.size else -1,
        "wall_time": res.wall_time,
    })
    return row


_LOOP = {}


def _loop(fmu_dir):
    """This process's loaded FMUs (one Loop per worker process, reused by every problem)."""
    if fmu_dir not in _LOOP:
        import fmu_tools

        if fmu_dir:
            fmu_tools.FMU_DIR = Path(fmu_dir)
        _LOOP[fmu_dir] = cosim.Loop()
    return _LOOP[fmu_dir]


def _worker_fmu_dir(fmu_dir):
    if fmu_dir != "uploaded":
        return fmu_dir
    from distributed import get_worker

    return get_worker().local_directory


def run_problem(task):
    """Run one problem on this worker's loop; the row (an ``error`` row when the loop raised)."""
    k, seed = task["id"], task["seed"]
    crash = task.get("crash")
    if crash and crash["id"] == k:
        try:
            os.close(os.open(crash["marker"], os.O_CREAT | os.O_EXCL | os.O_WRONLY))
            os._exit(17)  # fault injection: this worker dies on its first attempt at problem k
        except FileExistsError:
            pass
    worker = os.getpid()
    params = {}
    try:
        params, sc = build(task["campaign"], task["base"], seed, k, task["mc"])
        measure, actuate = hooks(params, seed, k)
        res = cosim.simulate(sc, loop=_loop(_worker_fmu_dir(task["fmu_dir"])), measure=measure, actuate=actuate)
        row = row_of(k, seed, params, sc, res, path=True if task["campaign"]["accept"].get("path") else None)
    except Exception as e:  # noqa: BLE001 - a failed problem is a row, not a lost campaign
        for loop in _LOOP.values():  # the next problem starts on freshly loaded FMUs
            try:
                loop.close()
            except Exception:  # noqa: BLE001, S110 - a broken instance may refuse to close
                pass
        _LOOP.clear()
        row = {"problem_id": k, "seed": seed, **{f"p.{n}": _value(v) for n, v in params.items()},
               "error": f"{type(e).__name__}: {e}"[:4000]}
    row["worker"] = worker
    return row


# ---------------------------------------------------------------------------------------- the store


class Store:
    """``DIR/results.parquet`` plus the parts written while a campaign runs."""

    def __init__(self, out):
        self.out = Path(out)
        self.parts = self.out / "parts"
        self.results = self.out / "results.parquet"
        self.parts.mkdir(parents=True, exist_ok=True)
        self._n = len(list(self.parts.glob("part-*.parquet")))

    def _files(self):
        return ([self.results] if self.results.exists() else []) + sorted(self.parts.glob("part-*.parquet"))

    def read(self):
        """All rows stored so far as a pyarrow Table (duplicates dropped, sorted by problem id)."""
        import pyarrow as pa
        import pyarrow.compute as pc
        import pyarrow.parquet as pq

        tables = [pq.read_table(f) for f in self._files()]
        if not tables:
            return None
        table = pa.concat_tables(tables, promote_options="permissive")
        ids = table.column("problem_id").to_numpy()
        _, first = np.unique(ids, return_index=True)
        table = table.take(pa.array(np.sort(first)))
        return table.take(pc.sort_indices(table, [("problem_id", "ascending")]))

    def done(self):
        import pyarrow.parquet as pq

        ids = set()
        for f in self._files():
            ids.update(pq.read_table(f, columns=["problem_id"]).column(0).to_pylist())
        return ids

    def write(self, rows):
        """One part file per batch, written atomically (a killed client loses at most this batch)."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        if not rows:
            return
        path = self.parts / f"part-{self._n:06d}.parquet"
        self._n += 1
        tmp = path.with_suffix(".tmp")
        pq.write_table(pa.Table.from_pylist(rows), tmp)
        tmp.rename(path)

    def compact(self):
        """Merge the parts into results.parquet; return the table."""
        import pyarrow.parquet as pq

        table = self.read()
        if table is None:
            return None
        tmp = self.results.with_suffix(".tmp")
        pq.write_table(table, tmp)
        tmp.rename(self.results)
        for f in self.parts.glob("part-*.parquet"):
            f.unlink()
        return table


def _fill(rows):
    """Rows with the same keys (missing ones as None), so that a batch has one schema."""
    keys = list(dict.fromkeys(k for r in rows for k in r))
    return [{k: r.get(k) for k in keys} for r in rows]


# ---------------------------------------------------------------------------------------- progress


class Progress:
    """Progress with the running failure counts: a bar on a TTY, log lines every ``every`` s otherwise."""

    def __init__(self, total, skipped, tty=None, every=10.0):
        self.total, self.skipped, self.done = total, skipped, 0
        self.tty = sys.stderr.isatty() if tty is None else tty
        self.every, self.started, self.last = every, time.perf_counter(), -math.inf
        self.counts = {"errors": 0, "violations": 0, "penetrations": 0, "not converged": 0}

    def add(self, row):
        self.done += 1
        if row.get("error"):
            self.counts["errors"] += 1
            return
        self.counts["violations"] += bool(row["violations"] or row["silent_collisions"] or row["inexact_predicting_collision"])
        self.counts["penetrations"] += row["min_clearance"] < PENETRATION
        self.counts["not converged"] += not row["converged"]

    def line(self):
        elapsed = time.perf_counter() - self.started
        rate = self.done / elapsed if elapsed > 0 else 0.0
        left = self.total - self.done
        eta = f"{left / rate / 60:.1f} min" if rate > 0 else "?"
        fails = ", ".join(f"{n} {v}" for n, v in self.counts.items())
        return (f"{self.skipped + self.done}/{self.skipped + self.total} "
                f"({100 * (self.skipped + self.done) / max(self.skipped + self.total, 1):.1f} %), "
                f"{rate:.2f} problems/s, ETA {eta}; {fails}")

    def show(self, force=False):
        now = time.perf_counter()
        if self.tty:
            pct = (self.skipped + self.done) / max(self.skipped + self.total, 1)
            bar = "#" * int(25 * pct) + "." * (25 - int(25 * pct))
            sys.stderr.write(f"\r[{bar}] {self.line()}   ")
            if force:
                sys.stderr.write("\n")
        elif force or now - self.last >= self.every:
            self.last = now
            sys.stderr.write(f"campaign: {self.line()}\n")
        sys.stderr.flush()


# ---------------------------------------------------------------------------------------- run


def _fingerprint(c, seed):
    keep = {k: v for k, v in c.items() if k not in ("problems", "batch", "file", "title")}
    return json.dumps({"campaign": keep, "seed": seed}, sort_keys=True)


def _client(args):
    from distributed import Client, LocalCluster

    if args.scheduler:
        return Client(args.scheduler), None
    workers = args.workers or os.cpu_count() or 1
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                           silence_logs=40)
    return Client(cluster), cluster


def _ship(client, args):
    """The FMU directory the workers use: local path, shared ``--fmu-dir``, or uploaded files."""
    if args.fmu_dir:
        return str(Path(args.fmu_dir).resolve())
    if not args.scheduler:
        return str(FMU_DIR)
    here = Path(__file__).resolve().parent
    # Saved, not imported: every Dask server has its directory on sys.path, so the workers import
    # them when the first task arrives, and a scheduler in this process (a LocalCluster) does not
    # replace this process's modules.
    for path in [FMU_DIR / f"{m}.fmu" for m in MODELS] + [here / n for n in ("fmu_tools.py", "cosim.py", "campaign.py")]:
        client.upload_file(str(path), load=False)
    return "uploaded"


def run(args):
    c = load_campaign(args.campaign)
    seed = c["seed"] if args.seed is None else args.seed
    n = size(c, args.problems)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    meta = out / "campaign.json"
    fingerprint = _fingerprint(c, seed)
    if meta.exists() and json.loads(meta.read_text())["fingerprint"] != fingerprint:
        raise ValueError(f"{out} holds the results of another campaign or seed; use another --out")
    store = Store(out)
    done = store.done()
    todo = [k for k in range(n) if k not in done]
    print(f"campaign {c['title']!r}: {n} problems (seed {seed}), {n - len(todo)} already in {out}, "
          f"{len(todo)} to run", file=sys.stderr)
    meta.write_text(json.dumps({"file": str(Path(args.campaign).resolve()), "title": c["title"], "seed": seed,
                                "problems": max(n, json.loads(meta.read_text())["problems"]) if meta.exists() else n,
                                "fingerprint": fingerprint}, indent=1))
    lost = []
    started = time.perf_counter()
    if todo:
        from distributed import as_completed

        client, cluster = _client(args)
        try:
            fmu_dir = _ship(client, args)
            crash = {"id": args.crash_on, "marker": str(out / f".crash-{args.crash_on}")} if args.crash_on is not None else None
            payload = [{**t, "fmu_dir": fmu_dir, "crash": crash} for t in tasks(c, seed, todo)]
            import campaign as worker_module  # by name, so that workers import it instead of unpickling __main__

            futures = client.map(worker_module.run_problem, payload, key=[f"problem-{seed}-{t['id']}" for t in payload],
                                 pure=False)
            progress = Progress(len(payload), n - len(todo))
            batch, flushed = [], time.perf_counter()
            for fut in as_completed(futures):
                try:
                    row = fut.result()
                except Exception as e:  # noqa: BLE001 - e.g. KilledWorker after repeated crashes
                    lost.append(f"{fut.key}: {type(e).__name__}: {e}")
                    continue
                finally:
                    fut.release()
                batch.append(row)
                progress.add(row)
                progress.show()
                if len(batch) >= c["batch"] or time.perf_counter() - flushed > 30:
                    store.write(_fill(batch))
                    batch, flushed = [], time.perf_counter()
            store.write(_fill(batch))
            progress.show(force=True)
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    table = store.compact()
    elapsed = time.perf_counter() - started
    ran = len(todo) - len(lost)
    print(f"campaign: {ran} problems in {elapsed:.1f} s ({ran / elapsed if elapsed > 0 else 0:.2f} problems/s); "
          f"{out / 'results.parquet'}: {0 if table is None else table.num_rows} rows", file=sys.stderr)
    if table is not None and not args.no_report:
        import campaign_report

        page = campaign_report.write_report(table, out, meta=json.loads(meta.read_text()),
                                            run={"problems": ran, "seconds": elapsed,
                                                 "workers": args.workers or os.cpu_count()})
        print(f"report: {page}", file=sys.stderr)
    for m in lost:
        print(f"campaign: LOST (rerun to retry) {m}", file=sys.stderr)
    return 1 if lost else 0


def replay(args):
    """Run one problem locally and print its checks and the per-step assertions."""
    c = load_campaign(args.campaign)
    seed = c["seed"] if args.seed is None else args.seed
    (task,) = tasks(c, seed, [args.replay])
    k = task["id"]
    params, sc = build(c, task["base"], seed, k, task["mc"])
    measure, actuate = hooks(params, seed, k)
    res = cosim.simulate(sc, measure=measure, actuate=actuate)
    chk = cosim.checks(res, sc)
    print(f"problem {k} of {args.campaign} (seed {seed}): {json.dumps(params)}")
    print(cosim.table([(f"problem {k}", chk, [])]))
    violations, silent, inexact = step_assertions(res.data, sc)
    for what, items in (("violations", violations), ("silent collisions", silent),
                        ("status 1 predicting a collision", inexact)):
        print(f"{what}: {len(items)}" + "".join(f"\n  {m}" for m in items))
    for t, status, category, message in res.log:
        print(f"  t={t:5.1f} [{status}] {category}: {message}")
    for t, cl in chk["negative_clearance"]:
        print(f"  penetration at t = {t:.1f} s: clearance {cl:.4f} m")
    if args.plot:
        import plots

        for p in plots.plot_run(res, Path(args.plot)):
            print(f"plot: {p}")
    return 0


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("campaign", help="campaign file (scripts/campaigns/*.toml)")
    parser.add_argument("--out", help="output directory (results.parquet, parts/, the report)")
    parser.add_argument("--problems", type=int, help="number of problems (default: the campaign's)")
    parser.add_argument("--workers", type=int, help="local workers (default: one per core)")
    parser.add_argument("--scheduler", help="address of an existing Dask scheduler, e.g. tcp://host:8786")
    parser.add_argument("--fmu-dir", help="a directory holding both FMUs that every worker can read")
    parser.add_argument("--seed", type=int, help="seed (default: the campaign's)")
    parser.add_argument("--replay", type=int, metavar="ID", help="run problem ID here and print its checks")
    parser.add_argument("--plot", metavar="DIR", help="with --replay: write the run's plots into DIR")
    parser.add_argument("--no-report", action="store_true", help="write no report")
    parser.add_argument("--crash-on", type=int, metavar="ID",
                        help="fault injection (tests): the worker running problem ID dies on its first attempt")
    args = parser.parse_args(argv)
    try:
        if args.replay is not None:
            return replay(args)
        if not args.out:
            parser.error("--out is required (except with --replay)")
        return run(args)
    except (ValueError, KeyError, FileNotFoundError, RuntimeError) as e:
        print(f"campaign: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
