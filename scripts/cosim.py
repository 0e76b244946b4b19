"""Couple the controller FMU arm_nmpc with the plant FMU two_link_arm and check the closed loop.

``simulate(scenario)`` runs one scenario of ``scripts/scenarios.toml`` through both FMUs
(``fmu_tools.Slave``, i.e. fmpy's ``FMU2Slave``) at the scenario's ``dt`` and returns the trajectory at
every communication point; ``checks(result, scenario)`` computes convergence, clearance, limits, cost,
solve times and status counts from it. Run as a script it prints the checks as a table, writes the
plots (``scripts/plots.py``) and exits non-zero when a scenario's outcome differs from its expectation.

Master sequences (``t_k = k dt``, both FMUs initialised with the plant at ``x0`` and the controller's
inputs set to ``x0`` during initialisation, so the controller's init-time solve ``u_init`` plans from
``x0``):

- ``gauss-seidel`` (default; the paper's zero-delay MPC): at each ``t_k``: read ``x(t_k)`` from the
  plant, set it as the controller's inputs, ``controller.doStep(t_k, dt)`` (it solves from ``x(t_k)``),
  read ``u_k``, set it on the plant, ``plant.doStep(t_k, dt)``. The command held over
  ``[t_k, t_k + dt)`` is the solve from ``x(t_k)``. ``u_init`` is not applied: the controller restores
  its warm start after the init-time solve, so its first step reproduces ``u_init`` exactly.
- ``jacobi``: the exchange after initialisation gives the plant ``u_init`` (over ``[t_0, t_1)``); at
  each ``t_k`` both FMUs step with the values exchanged at ``t_k`` (the controller sees ``x(t_k)``),
  then the outputs are exchanged. The solve from ``x(t_k)`` is applied over ``[t_{k+1}, t_{k+2})``: one
  step late. ``delay_compensation`` defaults to true here: the controller then predicts ``x(t_{k+1})``
  from ``x(t_k)`` and its previous command (the one in flight) and plans from there.
  ``zero_start=True`` reproduces ``fmpy.ssp.simulate_ssp``, which starts every connector at 0: the
  plant gets ``u = 0`` over ``[t_0, t_1)`` and the controller's first step sees the measurement 0.

Row ``k`` of the result is communication point ``t_k``: the plant's outputs at ``t_k`` (``clearance``
is the plant's minimum over ``[t_{k-1}, t_k]``, at ``t_0`` the instant), the command ``u1, u2`` the
plant holds over ``[t_k, t_{k+1})`` and the controller outputs of the solve that produced it
(``status = -1`` and NaN where no solve did: ``zero_start`` row 0). The last row's command is what the
controller outputs at the stop time; it is not applied.
"""

import argparse
import math
import subprocess
import sys
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from fmu_tools import ROOT, Slave

SCENARIOS = ROOT / "scripts" / "scenarios.toml"
RESULTS = ROOT / "target" / "results"
ORDERINGS = ("gauss-seidel", "jacobi")

#: convergence: |x - x_target| below this (Euclidean over the 4 states, angles wrapped) ...
CONVERGENCE_TOL = 0.05
#: ... from some time to the end, and for at least this long [s] (a pass through the target at the
#: last sample is not convergence)
CONVERGENCE_HOLD = 1.0

STATE = ("theta1", "omega1", "theta2", "omega2")
PLANT_OUTPUTS = STATE + ("elbow_x", "elbow_y", "tip_x", "tip_y", "clearance", "energy")
CONTROLLER_REAL = (
    "u1",
    "u2",
    "cost",
    "solve_time",
    "predicted_clearance",
    "terminal_error",
    "kkt_residual",
    "max_slack",
)
CONTROLLER_INT = ("status", "iterations")
CONTROLLER_OUTPUTS = CONTROLLER_REAL + CONTROLLER_INT
#: controller log categories the harness switches on and keeps
LOG_CATEGORIES = ("logNmpcStatus", "logStatusWarning", "logStatusError")

DTYPE = np.dtype(
    [("time", np.float64)]
    + [(n, np.float64) for n in PLANT_OUTPUTS + CONTROLLER_REAL]
    + [(n, np.int32) for n in CONTROLLER_INT]
)

STATUS_INFEASIBLE = 2
STATUS_FALLBACK = 3


# ---------------------------------------------------------------------------------------- scenarios


def _merge(base, over):
    out = dict(base)
    for key, value in over.items():
        out[key] = _merge(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def load_scenarios(path=SCENARIOS):
    """All scenarios of the TOML file, each merged over ``[common]``, in file order; and the default name."""
    with open(path, "rb") as f:
        data = tomllib.load(f)
    common = data["common"]
    scenarios = {}
    for name, own in data["scenario"].items():
        sc = _merge(common, own)
        sc["name"] = name
        for key in ("title", "paper_claim", "note"):
            if key not in sc:
                raise ValueError(f"{path}: scenario {name!r} has no {key!r}")
        if len(sc["x0"]) != 4 or len(sc["target"]) != 2:
            raise ValueError(f"{path}: scenario {name!r}: x0 needs 4 values and target 2")
        scenarios[name] = sc
    default = data["default"]
    if default not in scenarios:
        raise ValueError(f"{path}: default scenario {default!r} is not defined")
    return scenarios, default


def get_scenario(name=None, path=SCENARIOS):
    """One scenario by name (default: the file's default scenario)."""
    scenarios, default = load_scenarios(path)
    name = name or default
    if name not in scenarios:
        raise KeyError(f"no scenario {name!r}; known: {', '.join(scenarios)}")
    return scenarios[name]


def _resolve(scenario):
    return get_scenario(scenario) if isinstance(scenario, str) or scenario is None else scenario


def obstacle_parameters(scenario):
    """obstacle_count and obstacle_x/y/r, obstacle2_x/y/r, ... (the same names in both FMUs)."""
    params = {"obstacle_count": len(scenario["obstacles"])}
    for i, (x, y, r) in enumerate(scenario["obstacles"]):
        prefix = "obstacle" if i == 0 else f"obstacle{i + 1}"
        params.update({f"{prefix}_x": x, f"{prefix}_y": y, f"{prefix}_r": r})
    return params


def controller_parameters(scenario, delay_compensation=False):
    """The controller's parameters for a scenario (without its measurement inputs)."""
    params = dict(scenario["controller"])
    params.update(scenario["arm"])
    params.update(obstacle_parameters(scenario))
    params["target_theta1"], params["target_theta2"] = scenario["target"]
    params["delay_compensation"] = bool(delay_compensation)
    return params


def plant_parameters(scenario):
    """The plant's parameters for a scenario: arm, obstacles and x0."""
    params = dict(scenario["arm"])
    params.update(obstacle_parameters(scenario))
    params.update({f"{n}_0": v for n, v in zip(STATE, scenario["x0"])})
    return params


# --------------------------------------------------------------------------------------- simulation

@dataclass
class Result:
    """A closed-loop run: one row per communication point (see the module docstring)."""

    scenario: dict
    ordering: str
    delay_compensation: bool
    data: np.ndarray
    #: the controller's warnings and errors: (time of the step, status, category, message)
    log: list = field(default_factory=list)
    #: the init-time outputs of the controller (its solve from x0 before the first step)
    init_outputs: dict = field(default_factory=dict)
    wall_time: float = 0.0

    def __getitem__(self, name):
        return self.data[name]

    def state(self):
        """The plant state as an array of shape (rows, 4)."""
        return np.column_stack([self.data[n] for n in STATE])


class _Progress:
    """A one-line progress bar on stderr."""

    def __init__(self, label, total, enabled):
        self.label, self.total, self.enabled, self.shown = label, total, enabled, -1

    def update(self, done):
        if not self.enabled:
            return
        percent = 100 * done // max(self.total, 1)
        if percent != self.shown:
            self.shown = percent
            bar = "#" * (percent // 4) + "." * (25 - percent // 4)
            sys.stderr.write(f"\r{self.label:<22} [{bar}] {percent:3d}%")
            sys.stderr.flush()

    def close(self):
        if self.enabled:
            sys.stderr.write("\n")
            sys.stderr.flush()


def _controller_row(ctrl):
    values = dict(zip(CONTROLLER_REAL, ctrl.get(*CONTROLLER_REAL)))
    values.update(zip(CONTROLLER_INT, ctrl.get(*CONTROLLER_INT)))
    return values


NO_SOLVE = {**{n: math.nan for n in CONTROLLER_REAL}, "u1": 0.0, "u2": 0.0, "status": -1, "iterations": 0}


class Loop:
    """The two FMU instances of a closed loop, loaded once and reused by :func:`simulate`.

    Each run after the first resets both instances (``fmi2Reset``: every variable back to its start
    value, the controller's warm start gone), so a run on a reused loop gives the same rows as a run
    on a fresh one while the archive is extracted and the binary loaded only once. An instance that
    refuses the reset (it failed in the run before) is freed and instantiated again.
    """

    def __init__(self):
        self.plant = Slave("two_link_arm", instance_name="plant")
        self.ctrl = Slave("arm_nmpc", instance_name="controller", logging_on=True)
        self.runs = 0

    def prepare(self):
        """Make both instances ready for ``initialize`` with empty logs."""
        if self.runs:
            for attr, model_id, name, logging_on in (
                ("plant", "two_link_arm", "plant", False),
                ("ctrl", "arm_nmpc", "controller", True),
            ):
                slave = getattr(self, attr)
                try:
                    slave.fmu.reset()
                except Exception:  # noqa: BLE001 - an instance in a failed state: start a new one
                    slave.close()
                    setattr(self, attr, Slave(model_id, instance_name=name, logging_on=logging_on))
                    continue
                del slave.log[:]
        self.runs += 1
        self.ctrl.fmu.setDebugLogging(True, list(LOG_CATEGORIES))

    def close(self):
        self.ctrl.close()
        self.plant.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def simulate(
    scenario=None,
    stop_time=None,
    ordering="gauss-seidel",
    progress=False,
    delay_compensation=None,
    zero_start=False,
    loop=None,
    measure=None,
    actuate=None,
):
    """Run a scenario (name or dict) through both FMUs; return a :class:`Result`.

    ``delay_compensation`` defaults to ``ordering == "jacobi"``; ``zero_start`` (Jacobi only) starts
    every exchanged value at 0 the way ``fmpy.ssp.simulate_ssp`` does. The scenario's ``set`` table,
    ``{"arm_nmpc": {name: value}, "two_link_arm": {name: value}}``, overrides FMU parameters after
    the scenario's own. ``loop`` (a :class:`Loop`) reuses loaded FMUs, otherwise the run loads its
    own and frees them. ``measure(t, x)`` returns the measurement the controller gets from the
    plant state ``x`` (e.g. with noise), ``actuate(t, u)`` the command the plant holds for the
    controller's ``u`` (e.g. an actuator fault); the rows keep the plant's state and the
    controller's command.
    """
    sc = _resolve(scenario)
    if ordering not in ORDERINGS:
        raise ValueError(f"ordering must be one of {ORDERINGS}, was {ordering!r}")
    if zero_start and ordering != "jacobi":
        raise ValueError("zero_start reproduces fmpy's SSP master and needs ordering='jacobi'")
    if delay_compensation is None:
        delay_compensation = ordering == "jacobi"
    stop_time = sc["stop_time"] if stop_time is None else stop_time
    dt = sc["controller"]["dt"]
    steps = int(round(stop_time / dt))
    if steps < 1 or abs(steps * dt - stop_time) > 1e-9 * max(1.0, stop_time):
        raise ValueError(f"stop_time must be a positive multiple of dt = {dt}, was {stop_time}")
    overrides = sc.get("set", {})
    measure = measure or (lambda _t, x: x)
    actuate = actuate or (lambda _t, u: u)

    started = time.perf_counter()
    bar = _Progress(sc["name"], steps, progress)
    rows = []
    log = []
    own = loop is None
    loop = Loop() if own else loop
    loop.prepare()
    plant, ctrl = loop.plant, loop.ctrl
    try:
        plant.initialize(**{**plant_parameters(sc), **overrides.get("two_link_arm", {})})
        x = plant.get(*STATE)
        ctrl.initialize(
            **{**controller_parameters(sc, delay_compensation), **overrides.get("arm_nmpc", {})},
            **dict(zip(STATE, x)),
        )
        seen = 0

        def collect(t):
            nonlocal seen
            for status, category, message in ctrl.log[seen:]:
                if status != "OK" or category in LOG_CATEGORIES:
                    log.append((t, status, category, message))
            seen = len(ctrl.log)

        collect(0.0)
        init_outputs = _controller_row(ctrl)

        # One getReal / setReal call per exchange rather than one per variable.
        plant_out = [plant.vars[n].valueReference for n in PLANT_OUTPUTS]
        ctrl_in = [ctrl.vars[n].valueReference for n in STATE]
        ctrl_real = [ctrl.vars[n].valueReference for n in CONTROLLER_REAL]
        ctrl_int = [ctrl.vars[n].valueReference for n in CONTROLLER_INT]
        plant_u = [plant.vars[n].valueReference for n in ("u1", "u2")]

        def outputs():
            values = dict(zip(CONTROLLER_REAL, ctrl.fmu.getReal(ctrl_real)))
            values.update(zip(CONTROLLER_INT, ctrl.fmu.getInteger(ctrl_int)))
            return values

        def row(t, y, c):
            rows.append((t, *y, *(c[n] for n in CONTROLLER_REAL), *(c[n] for n in CONTROLLER_INT)))

        def command(t, c):
            plant.fmu.setReal(plant_u, [float(v) for v in actuate(t, (c["u1"], c["u2"]))])

        def measurement(t, x):
            ctrl.fmu.setReal(ctrl_in, [float(v) for v in measure(t, x)])

        if ordering == "gauss-seidel":
            for k in range(steps + 1):
                t = k * dt
                y = plant.fmu.getReal(plant_out)
                measurement(t, y[:4])
                ctrl.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=dt)
                collect(t)
                c = outputs()
                row(t, y, c)
                if k == steps:
                    break
                command(t, c)
                plant.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=dt)
                bar.update(k + 1)
        else:
            if zero_start:
                ctrl.set(**{n: 0.0 for n in STATE})
                c = dict(NO_SOLVE)
            else:
                c = dict(init_outputs)
            command(0.0, c)
            for k in range(steps + 1):
                t = k * dt
                y = plant.fmu.getReal(plant_out)
                row(t, y, c)
                if k == steps:
                    break
                ctrl.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=dt)
                plant.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=dt)
                collect(t)
                c = outputs()
                measurement(t + dt, plant.fmu.getReal(plant_out[:4]))
                command(t + dt, c)
                bar.update(k + 1)
    except Exception as e:
        raise RuntimeError(
            f"{sc['name']} ({ordering}) failed at row {len(rows)}: {e}\n"
            f"controller log:\n{ctrl.messages()[-2000:]}\nplant log:\n{plant.messages()[-2000:]}"
        ) from e
    finally:
        bar.close()
        if own:
            loop.close()
    return Result(
        scenario=sc,
        ordering=ordering,
        delay_compensation=bool(delay_compensation),
        data=np.array(rows, dtype=DTYPE),
        log=log,
        init_outputs=init_outputs,
        wall_time=time.perf_counter() - started,
    )


# ------------------------------------------------------------------------------------------- checks


def wrap(angle):
    """Angle mapped to (-pi, pi]."""
    return math.pi - np.mod(math.pi - np.asarray(angle, dtype=float), 2 * math.pi)


def errors(data, scenario):
    """e = x - x_target per row, angles wrapped to (-pi, pi] relative to the target; shape (rows, 4)."""
    tg1, tg2 = scenario["target"]
    return np.column_stack(
        [wrap(data["theta1"] - tg1), data["omega1"], wrap(data["theta2"] - tg2), data["omega2"]]
    )


def checks(result, scenario=None):
    """The closed-loop checks of a run (a :class:`Result` or a structured array with its fields).

    Keys: ``converged``, ``convergence_time`` (the first time from which |e| < tol to the end),
    ``final_error``, ``min_clearance`` and ``negative_clearance`` ([(time, clearance)] of every step
    that dipped below 0, time = end of the step), ``max_abs_u`` / ``u_max`` / ``u_within_limits``,
    ``max_abs_omega`` / ``omega_max`` / ``omega_within_limits`` (samples only), ``cost`` (sum over the
    steps of e'Qe + u'Ru, state at the step's start and the command held over it), ``solve_time_median``
    and ``solve_time_max`` [s], ``infeasible_steps`` (status 2), ``fallback_steps`` (status 3),
    ``inexact_steps`` (status 1), ``infeasible_at_start`` (the first solve has status 2),
    ``first_feasible_time`` (first solve with status 0 or 1).
    """
    data = result.data if isinstance(result, Result) else result
    sc = scenario or result.scenario
    ctl = sc["controller"]
    t = data["time"]
    err = np.linalg.norm(errors(data, sc), axis=1)
    inside = err < CONVERGENCE_TOL
    outside = np.flatnonzero(~inside)
    first_in = 0 if outside.size == 0 else outside[-1] + 1
    converged = first_in < len(t) and t[-1] - t[first_in] >= CONVERGENCE_HOLD - 1e-9
    clearance = data["clearance"]
    negative = [(float(t[i]), float(clearance[i])) for i in np.flatnonzero(clearance < 0)]

    applied = data[:-1]  # the last row's command is not applied
    u_max = [ctl["u1_max"], ctl["u2_max"]]
    omega_max = [ctl["omega1_max"], ctl["omega2_max"]]
    max_u = [float(np.max(np.abs(applied[n]))) for n in ("u1", "u2")]
    max_w = [float(np.max(np.abs(data[n]))) for n in ("omega1", "omega2")]
    q = np.array([ctl["q1"], ctl["q2"], ctl["q3"], ctl["q4"]])
    r = np.array([ctl["r1"], ctl["r2"]])
    e = errors(applied, sc)
    u = np.column_stack([applied["u1"], applied["u2"]])
    cost = float(np.sum(e**2 @ q) + np.sum(u**2 @ r))

    status = data["status"]
    solved = status >= 0
    solve_times = data["solve_time"][solved]
    feasible = np.flatnonzero((status == 0) | (status == 1))
    first = np.flatnonzero(solved)
    return {
        "converged": bool(converged),
        "convergence_time": float(t[first_in]) if converged else None,
        "final_error": float(err[-1]),
        "min_clearance": float(np.min(clearance)),
        "negative_clearance": negative,
        "max_abs_u": max_u,
        "u_max": u_max,
        "u_within_limits": all(m <= lim * (1 + 1e-9) for m, lim in zip(max_u, u_max)),
        "max_abs_omega": max_w,
        "omega_max": omega_max,
        "omega_within_limits": all(m <= lim * (1 + 1e-6) for m, lim in zip(max_w, omega_max)),
        "cost": cost,
        "solve_time_median": float(np.median(solve_times)) if solve_times.size else math.nan,
        "solve_time_max": float(np.max(solve_times)) if solve_times.size else math.nan,
        "infeasible_steps": int(np.sum(status == STATUS_INFEASIBLE)),
        "fallback_steps": int(np.sum(status == STATUS_FALLBACK)),
        "inexact_steps": int(np.sum(status == 1)),
        "infeasible_at_start": bool(first.size and status[first[0]] == STATUS_INFEASIBLE),
        "first_feasible_time": float(t[feasible[0]]) if feasible.size else None,
    }


def mismatches(chk, scenario):
    """Where the measured outcome differs from the scenario's ``expect`` table: a list of messages."""
    out = []
    for key, want in scenario.get("expect", {}).items():
        if key == "max_convergence_time":
            got = chk["convergence_time"]
            if got is None or got > want + 1e-9:
                out.append(f"convergence by {want} s expected, got {got}")
            continue
        if key == "max_final_error":
            if not chk["final_error"] < want:
                out.append(f"final error below {want} expected, got {chk['final_error']:.3g}")
            continue
        got = {
            "converged": chk["converged"],
            "infeasible_at_start": chk["infeasible_at_start"],
            "clearance_nonnegative": chk["min_clearance"] >= 0.0,
            "u_within_limits": chk["u_within_limits"],
            "omega_within_limits": chk["omega_within_limits"],
        }.get(key)
        if got is None:
            raise KeyError(f"scenario {scenario['name']!r}: unknown expectation {key!r}")
        if got != want:
            out.append(f"{key} = {want} expected, got {got}")
    return out


# ------------------------------------------------------------------------------------------- report

COLUMNS = (
    "scenario",
    "converged",
    "min clear [m]",
    "max|u| [N m]",
    "max|w| [rad/s]",
    "cost",
    "solve med/max [ms]",
    "infeas/fallb",
    "expected",
)


def _cells(name, chk, bad):
    conv = f"yes @ {chk['convergence_time']:.1f} s" if chk["converged"] else f"no (|e|={chk['final_error']:.2f})"
    return (
        name,
        conv,
        f"{chk['min_clearance']:+.3f}",
        "/".join(f"{m:.2f}" for m in chk["max_abs_u"]),
        "/".join(f"{m:.2f}" for m in chk["max_abs_omega"]),
        f"{chk['cost']:.0f}",
        f"{1e3 * chk['solve_time_median']:.1f}/{1e3 * chk['solve_time_max']:.1f}",
        f"{chk['infeasible_steps']}/{chk['fallback_steps']}",
        "ok" if not bad else "MISMATCH",
    )


def table(rows):
    """Plain-text table of [(name, checks, mismatches)]."""
    cells = [COLUMNS] + [_cells(*r) for r in rows]
    widths = [max(len(c[i]) for c in cells) for i in range(len(COLUMNS))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(row, widths)) for row in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    for name, _, bad in rows:
        for m in bad:
            lines.append(f"{name}: {m}")
    return "\n".join(lines)


def _commit():
    """The checked-out commit (``+dirty`` with uncommitted changes), or ``unknown`` without git."""
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                             check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT,
                               capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return rev + ("+dirty" if dirty else "")


def _md(text):
    """One markdown table cell: on one line, pipes escaped."""
    return " ".join(str(text).split()).replace("|", "\\|")


def markdown(runs, ordering):
    """The README results table from [(scenario, result, checks, mismatches, plot paths)]."""
    out = [
        f"Closed loop through both FMUs (fmpy FMU2Slave, {ordering}, dt = 0.1 s, 30 s), generated by "
        f"`scripts/cosim.py --all` at commit {_commit()}. "
        "Convergence: |x - x_f| < 0.05 (angles wrapped) to the end. Clearance: "
        "the plant's dense minimum over each step. Cost: closed-loop sum of e'Qe + u'Ru over the steps. "
        "Status counts: steps with an infeasible OCP (2) / solver fallback (3).",
        "",
        "| scenario | paper | converged | min clearance [m] | max abs u1/u2 [N m] | max abs w1/w2 [rad/s] "
        "| cost | solve median/max [ms] | infeasible/fallback steps | expected | plots |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for sc, _, chk, bad, plots in runs:
        c = [_md(cell) for cell in _cells(sc["name"], chk, bad)]
        links = ", ".join(f"[{Path(p).name}]({_shown(p)})" for p in plots) or "-"
        out.append(
            f"| {sc['name']} | {sc.get('figure', '')} | {c[1]} | {c[2]} | {c[3]} | {c[4]} | {c[5]} | {c[6]} "
            f"| {c[7]} | {c[8]} | {links} |"
        )
    out += ["", "| scenario | what the paper claims | what we measured | why |", "|---|---|---|---|"]
    for sc, _, chk, bad, _ in runs:
        conv = f"converges at {chk['convergence_time']:.1f} s" if chk["converged"] else "does not converge"
        clear = "clearance >= 0" if chk["min_clearance"] >= 0 else f"clearance down to {chk['min_clearance']:.3f} m"
        start = "first OCP infeasible" if chk["infeasible_at_start"] else "first OCP feasible"
        measured = f"{conv}; {clear}; {start}; {chk['infeasible_steps']} infeasible steps"
        if not chk["omega_within_limits"]:
            measured += "; sampled speed above its limit"
        if bad:
            measured += " (differs from expectation: " + "; ".join(bad) + ")"
        out.append(f"| {sc['name']} | {_md(sc['paper_claim'])} | {_md(measured)} | {_md(sc['note'])} |")
    return "\n".join(out) + "\n"


def write_csv(result, path):
    """The trajectory as CSV (one row per communication point)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    names = result.data.dtype.names
    fmt = ["%.17g" if result.data.dtype[n].kind == "f" else "%d" for n in names]
    np.savetxt(path, np.column_stack([result.data[n] for n in names]), delimiter=",", header=",".join(names),
               comments="", fmt=fmt)
    return path


def _shown(path):
    path = Path(path).resolve()
    return path.relative_to(ROOT) if path.is_relative_to(ROOT) else path


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", action="append", help="scenario name (repeatable; default: the default scenario)")
    parser.add_argument("--all", action="store_true", help="run every scenario")
    parser.add_argument("--list", action="store_true", help="list the scenarios and exit")
    parser.add_argument("--stop-time", type=float, help="stop time [s] (default: the scenario's)")
    parser.add_argument("--ordering", choices=ORDERINGS, default="gauss-seidel")
    parser.add_argument("--plot", action=argparse.BooleanOptionalAction, default=True,
                        help="write the plots under target/results/<scenario>/ (default: on)")
    parser.add_argument("--csv", metavar="PATH", help="write the trajectory (a directory when several scenarios run)")
    parser.add_argument("--markdown", metavar="PATH",
                        help="write the results table (default with --all: target/results/README_table.md)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    args = parser.parse_args(argv)

    scenarios, default = load_scenarios()
    if args.list:
        for name, sc in scenarios.items():
            print(f"{name:<22} {sc['title']}{'  (default)' if name == default else ''}")
        return 0
    names = list(scenarios) if args.all else (args.scenario or [default])
    unknown = [n for n in names if n not in scenarios]
    if unknown:
        parser.error(f"unknown scenario {', '.join(unknown)}; known: {', '.join(scenarios)}")

    if args.plot:
        import plots  # matplotlib only when plotting
    progress = not args.no_progress and sys.stderr.isatty()

    runs = []
    for name in names:
        sc = scenarios[name]
        res = simulate(sc, stop_time=args.stop_time, ordering=args.ordering, progress=progress)
        chk = checks(res, sc)
        bad = mismatches(chk, sc) if args.stop_time is None else []
        paths = []
        if args.plot:
            paths = plots.plot_run(res, RESULTS / name)
            if name == default:
                paths.append(plots.animate(res, RESULTS / name / "arm.gif"))
        if args.csv:
            target = Path(args.csv) / f"{name}.csv" if len(names) > 1 else Path(args.csv)
            paths.append(write_csv(res, target))
        runs.append((sc, res, chk, bad, paths))
        for t, status, category, message in res.log:
            print(f"  {name} t={t:5.1f} [{status}] {category}: {message}", file=sys.stderr)

    print(table([(sc["name"], chk, bad) for sc, _, chk, bad, _ in runs]))
    for sc, res, _, _, paths in runs:
        for p in paths:
            print(f"{sc['name']}: {_shown(p)}")
    md = args.markdown or (RESULTS / "README_table.md" if args.all else None)
    if md:
        Path(md).parent.mkdir(parents=True, exist_ok=True)
        Path(md).write_text(markdown(runs, args.ordering))
        print(f"results table: {_shown(md)}")
    if args.stop_time is not None:
        print("(--stop-time given: expectations not checked)")
    return 1 if any(bad for *_, bad, _ in runs) else 0


if __name__ == "__main__":
    sys.exit(main())
