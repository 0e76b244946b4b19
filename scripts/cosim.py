"""Couple the controller FMU arm_nmpc with the plant FMU two_link_arm and check the closed loop.

``simulate(scenario)`` runs one scenario of ``scripts/scenarios.toml`` through both FMUs
(``fmu_tools.Slave``, i.e. fmpy's ``FMU2Slave``) at the scenario's ``dt`` and returns the trajectory at
every communication point; ``checks(result, scenario)`` computes convergence, clearance, limits, cost,
solve times and status counts from it. Run as a script it prints the checks as a table, writes the
plots (``scripts/plots.py``) and exits non-zero when a scenario's outcome differs from its expectation.

User scenarios: ``load_scenarios(FILE)`` reads any file of the same TOML form over the built-in
``[common]``; ``prepare(scenario, parse_set(["arm_nmpc.horizon=25"]))`` applies parameter overrides.
A scenario dict may carry ``"set": {"arm_nmpc": {name: value}, "two_link_arm": {name: value}}``
(values typed as the model description declares them), which ``simulate`` gives each FMU after the
scenario's own parameters (and, for the controller, after its measurement inputs); ``prepare`` also
makes the target, ``x0`` and the ``controller`` table agree with it, so the checks use the values set.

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
import copy
import difflib
import functools
import math
import subprocess
import sys
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import obstacle
from fmu_tools import ROOT, Slave, fmu_path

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
CONTROLLER_INT = ("status", "iterations", "horizon_used", "qp_iterations")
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
#: the controller's status while its target is not reachable (in an obstacle, or not holdable)
STATUS_TARGET_UNREACHABLE = 5


# ---------------------------------------------------------------------------------------- scenarios

#: model identifier -> the instance name the harness gives it (accepted as an alias in names)
MODELS = {"arm_nmpc": "controller", "two_link_arm": "plant"}
ALIASES = {**{m: m for m in MODELS}, **{i: m for m, i in MODELS.items()}}
FILE_KEYS = ("default", "common", "scenario")
SCENARIO_KEYS = (
    "title", "figure", "paper_claim", "note", "stop_time", "x0", "target", "obstacles", "arm",
    "controller", "expect", "set", "motion", "targets",
)
#: keys of one ``motion`` entry
MOTION_KEYS = ("obstacle", "velocity", "waypoints")
EXPECTATIONS = (
    "converged", "max_convergence_time", "max_final_error", "infeasible_at_start", "clearance_nonnegative",
    "u_within_limits", "omega_within_limits", "target_reported", "settled",
)
#: the tuning of the controller: the task suite's scenarios (``task_*``) give these the FMU's own
#: start values, the paper's scenarios the paper's (``[common.controller]``)
TUNING_READ = (
    "approach", "horizon", "epsilon", "q1", "q2", "q3", "q4", "r1", "r2", "u1_max", "u2_max",
    "omega1_max", "omega2_max", "dt", "integrator", "state_constraints", "input_cost", "max_iterations",
    "max_qp_iterations",
)

#: controller parameters the harness derives from scenario fields other than its `controller` table
DERIVED_BY_HARNESS = ("target_theta1", "target_theta2", "delay_compensation")


class ScenarioError(ValueError):
    """A user error in a scenario file, a scenario name or a ``--set``: ``main`` prints it as one line
    and exits with 2."""


class UnknownScenario(ScenarioError, KeyError):
    """No scenario of that name."""

    def __str__(self):
        return self.args[0]


def _merge(base, over):
    out = dict(base)
    for key, value in over.items():
        out[key] = _merge(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def _close_list(word, candidates):
    lower = {c.lower(): c for c in candidates}
    return [lower[c] for c in difflib.get_close_matches(word.lower(), list(lower), n=4, cutoff=0.6)]


def _close(word, candidates):
    """' (did you mean a, b?)' for the candidates close to ``word`` (case ignored), else ''."""
    hits = _close_list(word, candidates)
    return f" (did you mean {', '.join(hits)}?)" if hits else ""


def _known(table, keys, where):
    for key in table:
        if key not in keys:
            raise ScenarioError(f"{where}: unknown key {key!r}{_close(key, keys)}")


def _read_toml(path):
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except OSError as e:
        raise ScenarioError(f"cannot read {path}: {e.strerror or e}") from None
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{path}: not valid TOML: {e}") from None


def _is_number(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _check_shape(sc, where):
    """The scenario's fields have the types and lengths the harness needs."""

    def numbers(key, n):
        v = sc.get(key)
        if not (isinstance(v, list) and len(v) == n and all(map(_is_number, v))):
            raise ScenarioError(f"{where}: {key} needs {n} numbers, was {v!r}")

    numbers("x0", 4)
    numbers("target", 2)
    obstacles = sc.get("obstacles")
    if not (isinstance(obstacles, list)
            and all(isinstance(o, list) and len(o) == 3 and all(map(_is_number, o)) for o in obstacles)):
        raise ScenarioError(f"{where}: obstacles must be a list of [x, y, r], was {obstacles!r}")
    _check_motion(sc, where)
    targets = sc.get("targets", [])
    if not (isinstance(targets, list)
            and all(isinstance(e, list) and len(e) == 3 and all(map(_is_number, e)) for e in targets)):
        raise ScenarioError(f"{where}: targets must be a list of [t, theta1, theta2], was {targets!r}")
    times = [e[0] for e in targets]
    if times != sorted(set(times)) or any(t < 0 for t in times):
        raise ScenarioError(f"{where}: targets' times must be >= 0 and increasing, were {times}")
    for key in ("arm", "controller", "expect", "set"):
        if not isinstance(sc.get(key, {}), dict):
            raise ScenarioError(f"{where}: {key} must be a table, was {sc[key]!r}")
    if not _is_number(sc.get("stop_time")) or not sc["stop_time"] > 0:
        raise ScenarioError(f"{where}: stop_time must be a positive number, was {sc.get('stop_time')!r}")
    if not _is_number(sc["controller"].get("dt")):
        raise ScenarioError(f"{where}: controller.dt must be a number, was {sc['controller'].get('dt')!r}")
    _known(sc.get("expect", {}), EXPECTATIONS, f"{where}: expect")
    sets = {}
    for model, values in sc.get("set", {}).items():
        if model not in ALIASES:
            raise ScenarioError(f"{where}: set.{model}: unknown model{_close(model, list(ALIASES))}")
        if not isinstance(values, dict):
            raise ScenarioError(f"{where}: set.{model} must be a table of parameter values")
        sets.setdefault(ALIASES[model], {}).update(values)
    sc["set"] = sets


def _check_motion(sc, where):
    """``motion``: a list of ``{obstacle = i (1-based), velocity = [vx, vy], waypoints = [[t, x, y], ...]}``,
    one entry per moving obstacle."""
    motion = sc.get("motion", [])
    if not isinstance(motion, list) or not all(isinstance(m, dict) for m in motion):
        raise ScenarioError(f"{where}: motion must be a list of tables, was {motion!r}")
    seen = set()
    for m in motion:
        _known(m, MOTION_KEYS, f"{where}: motion")
        i = m.get("obstacle")
        if not (isinstance(i, int) and not isinstance(i, bool) and 1 <= i <= len(sc["obstacles"])) or i in seen:
            raise ScenarioError(f"{where}: motion: obstacle must name one of obstacles 1..{len(sc['obstacles'])} "
                                f"once, was {i!r}")
        seen.add(i)
        v = m.get("velocity", [0.0, 0.0])
        if not (isinstance(v, list) and len(v) == 2 and all(map(_is_number, v))):
            raise ScenarioError(f"{where}: motion of obstacle {i}: velocity needs 2 numbers, was {v!r}")
        wps = m.get("waypoints", [])
        if not (isinstance(wps, list)
                and all(isinstance(w, list) and len(w) == 3 and all(map(_is_number, w)) for w in wps)):
            raise ScenarioError(f"{where}: motion of obstacle {i}: waypoints must be a list of [t, x, y], "
                                f"was {wps!r}")
        times = [w[0] for w in wps]
        if times != sorted(set(times)) or any(t <= 0 for t in times):
            raise ScenarioError(f"{where}: motion of obstacle {i}: waypoint times must be > 0 and increasing, "
                                f"were {times}")


def segments(scenario, i):
    """Obstacle ``i``'s (0-based) motion as segments ``(t, x, y, vx, vy)``: from time t it is at (x, y)
    and moves at (vx, vy) until the next segment. Without waypoints one segment from 0 at its
    velocity; with them a straight line from the start to each waypoint in turn, then the entry's
    ``velocity`` (default: at rest) after the last."""
    x, y, _ = scenario["obstacles"][i]
    m = next((m for m in scenario.get("motion", []) if m["obstacle"] == i + 1), {})
    v = [float(c) for c in m.get("velocity", [0.0, 0.0])]
    points = [(0.0, x, y)] + [tuple(map(float, w)) for w in m.get("waypoints", [])]
    out = []
    for (t0, x0, y0), (t1, x1, y1) in zip(points, points[1:]):
        out.append((t0, x0, y0, (x1 - x0) / (t1 - t0), (y1 - y0) / (t1 - t0)))
    t_last, x_last, y_last = points[-1]
    out.append((t_last, x_last, y_last, v[0], v[1]))
    return out


def obstacle_at(scenario, i, t):
    """Where obstacle ``i`` (0-based) is at time ``t``: (x, y)."""
    t0, x, y, vx, vy = [s for s in segments(scenario, i) if s[0] <= t][-1]
    return x + vx * (t - t0), y + vy * (t - t0)


def final_target(scenario):
    """The target convergence is measured to: the last of ``targets``, else ``target``."""
    targets = scenario.get("targets") or []
    return list(targets[-1][1:]) if targets else list(scenario["target"])


def initial_target(scenario):
    """The target at the start: ``targets``' entry at t = 0 if it has one, else ``target``."""
    targets = scenario.get("targets") or []
    return list(targets[0][1:]) if targets and targets[0][0] == 0 else list(scenario["target"])


def events(scenario, dt):
    """``{step k: {model_id: {variable: value}}}``: what the harness sets on the FMUs' inputs at the
    communication point k dt, before stepping them: each obstacle's position and velocity at the start
    of each motion segment (both FMUs), each target change (the controller). A time must be a multiple
    of dt."""
    out = {}

    def at(t, what):
        k = round(t / dt)
        if abs(k * dt - t) > 1e-9 * max(1.0, t):
            raise ScenarioError(f"scenario {scenario['name']!r}: {what} at t = {t} s is not a multiple of dt = {dt}")
        return out.setdefault(k, {})

    for i in range(len(scenario["obstacles"])):
        for t, x, y, vx, vy in segments(scenario, i)[1:]:
            values = {obstacle.name(i, "x"): x, obstacle.name(i, "y"): y,
                      obstacle.name(i, "vx"): vx, obstacle.name(i, "vy"): vy}
            for model in MODELS:
                at(t, f"obstacle {i + 1}'s waypoint").setdefault(model, {}).update(values)
    for t, th1, th2 in scenario.get("targets") or []:
        if t > 0:
            at(t, "a target change").setdefault("arm_nmpc", {}).update(
                {"target_theta1": float(th1), "target_theta2": float(th2)})
    return out


def load_scenarios(path=SCENARIOS):
    """All scenarios of a scenario file, in file order, and the default name.

    Merge rule: a scenario is ``scripts/scenarios.toml``'s ``[common]`` (the built-in defaults), then
    the file's own ``[common]`` if it has one, then its ``[scenario.NAME]`` table, each merged over the
    previous one table by table (``controller``, ``arm``, ``expect`` and ``set`` key by key; any other
    value, arrays included, replaces). Everything but the scenario's parameters is optional:
    ``default`` is the first scenario, ``title`` its name, ``paper_claim``, ``note``, ``figure`` and
    ``expect`` empty. ``set`` is ``{model: {variable: value}}`` (model ``arm_nmpc``/``controller`` or
    ``two_link_arm``/``plant``), applied like ``--set`` (see :func:`prepare`).
    """
    path = Path(path)
    data = _read_toml(path)
    _known(data, FILE_KEYS, f"{path}")
    builtin = data if path.resolve() == SCENARIOS.resolve() else _read_toml(SCENARIOS)
    if not isinstance(data.get("common", {}), dict):
        raise ScenarioError(f"{path}: common must be a table")
    _known(data.get("common", {}), SCENARIO_KEYS, f"{path}: [common]")
    common = _merge(builtin["common"], data.get("common", {}))
    own_all = data.get("scenario")
    if not isinstance(own_all, dict) or not own_all:
        raise ScenarioError(f"{path}: no [scenario.NAME] table")
    scenarios = {}
    for name, own in own_all.items():
        where = f"{path}: scenario {name!r}"
        if not isinstance(own, dict):
            raise ScenarioError(f"{where} must be a table")
        _known(own, SCENARIO_KEYS, where)
        sc = _merge(common, own)
        sc["name"] = name
        sc.setdefault("title", name)
        for key in ("figure", "paper_claim", "note"):
            sc.setdefault(key, "")
        sc.setdefault("expect", {})
        _check_shape(sc, where)
        scenarios[name] = sc
    default = data.get("default", next(iter(scenarios)))
    if default not in scenarios:
        raise ScenarioError(f"{path}: default scenario {default!r} is not defined{_close(str(default), scenarios)}")
    return scenarios, default


def fmu_tuning():
    """The controller's default tuning: the start values of :data:`TUNING_READ` in its model
    description (what the task suite's scenarios state)."""
    variables = model_variables("arm_nmpc")
    return {n: typed_value("arm_nmpc", n, variables[n].start) for n in TUNING_READ}


def get_scenario(name=None, path=SCENARIOS):
    """One scenario by name (default: the file's default scenario)."""
    scenarios, default = load_scenarios(path)
    name = name or default
    if name not in scenarios:
        raise UnknownScenario(f"no scenario {name!r}{_close(name, scenarios)}; known: {', '.join(scenarios)}")
    return scenarios[name]


def _resolve(scenario):
    return get_scenario(scenario) if isinstance(scenario, str) or scenario is None else scenario


def obstacle_parameters(scenario):
    """obstacle_count and obstacle_x/y/r, obstacle2_x/y/r, ... (the same names in both FMUs), and the
    start velocity obstacle_vx/vy, ... of each obstacle that ``motion`` moves."""
    params = obstacle.parameters(scenario["obstacles"])
    for m in scenario.get("motion", []):
        i = m["obstacle"] - 1
        _, _, _, vx, vy = segments(scenario, i)[0]
        params.update({obstacle.name(i, "vx"): vx, obstacle.name(i, "vy"): vy})
    return params


def controller_parameters(scenario, delay_compensation=False):
    """The controller's parameters for a scenario (without its measurement inputs and ``set``)."""
    params = dict(scenario["controller"])
    params.update(scenario["arm"])
    params.update(obstacle_parameters(scenario))
    params["target_theta1"], params["target_theta2"] = initial_target(scenario)
    params["delay_compensation"] = bool(delay_compensation)
    return params


def plant_parameters(scenario):
    """The plant's parameters for a scenario: arm, obstacles and x0 (without ``set``)."""
    params = dict(scenario["arm"])
    params.update(obstacle_parameters(scenario))
    params.update({f"{n}_0": v for n, v in zip(STATE, scenario["x0"])})
    return params


def overrides(scenario, model_id):
    """The scenario's ``set`` values of one FMU, which ``simulate`` applies after its own parameters."""
    return dict(scenario.get("set", {}).get(model_id, {}))


def applied_parameters(scenario, model_id):
    """What one FMU is given for a scenario: its parameters with the ``set`` values on top."""
    base = controller_parameters(scenario) if model_id == "arm_nmpc" else plant_parameters(scenario)
    return {**base, **overrides(scenario, model_id)}


def obstacles_seen(scenario, model_id):
    """The circles [(x, y, r)] one FMU works with, ``set`` values included."""
    return obstacle.from_parameters(applied_parameters(scenario, model_id))


# ------------------------------------------------------------------------------ names and values


@functools.cache
def model_variables(model_id):
    """{name: fmpy ScalarVariable} of the built FMU ``target/fmu/<model_id>.fmu``."""
    from fmpy import read_model_description

    try:
        path = fmu_path(model_id)
    except FileNotFoundError as e:
        raise ScenarioError(str(e)) from None
    return {v.name: v for v in read_model_description(str(path)).modelVariables}


def resolve_name(name):
    """``MODEL.VARIABLE`` (model ``arm_nmpc``/``controller`` or ``two_link_arm``/``plant``) or a bare
    ``VARIABLE`` (every FMU that has it) -> [(model_id, variable)]; an unknown name is an error that
    lists the close matches."""
    model, dot, var = name.partition(".")
    if dot:
        if model not in ALIASES:
            raise ScenarioError(
                f"unknown model {model!r} in {name!r}{_close(model, list(ALIASES))}; "
                "names are arm_nmpc.VARIABLE or two_link_arm.VARIABLE (or controller., plant.)"
            )
        model = ALIASES[model]
        if var not in model_variables(model):
            raise ScenarioError(f"{model} has no variable {var!r}{_close(var, model_variables(model))}")
        return [(model, var)]
    found = [(m, name) for m in MODELS if name in model_variables(m)]
    if not found:
        where = {}
        for m in MODELS:
            for v in model_variables(m):
                where.setdefault(v, []).append(f"{m}.{v}")
        hits = [q for v in _close_list(name, where) for q in where[v]]
        hint = f" (did you mean {', '.join(hits)}?)" if hits else ""
        raise ScenarioError(f"no FMU has a variable {name!r}{hint}")
    return found


_TRUE, _FALSE = ("true", "1", "yes", "on"), ("false", "0", "no", "off")


def typed_value(model_id, name, raw):
    """``raw`` (a string from the command line or a TOML value) as the type the model description
    declares for ``model_id.name``; only parameters and inputs can be given values."""
    v = model_variables(model_id)[name]
    full = f"{model_id}.{name}"
    if v.causality not in ("parameter", "input") or v.variability == "constant":
        kind = "a constant" if v.variability == "constant" else f"{'an' if v.causality[0] in 'aeiou' else 'a'} {v.causality}"
        raise ScenarioError(f"{full} is {kind}; only parameters and inputs can be set")
    text = raw.strip() if isinstance(raw, str) else None
    bad = ScenarioError(f"{full} is {'an' if v.type[0] in 'IE' else 'a'} {v.type}, was {raw!r}")
    if v.type == "Real":
        if _is_number(raw):
            return float(raw)
        try:
            return float(text)
        except (TypeError, ValueError):
            raise bad from None
    if v.type in ("Integer", "Enumeration"):
        if v.type == "Enumeration" and text is not None and v.declaredType is not None:
            items = {i.name: int(i.value) for i in v.declaredType.items}
            if text in items:
                return items[text]
        if isinstance(raw, bool):
            raise bad
        try:
            value = int(text) if text is not None else raw
        except ValueError:
            raise bad from None
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if not isinstance(value, int) or not -(2**31) <= value < 2**31:
            raise bad
        if v.type == "Enumeration" and v.declaredType is not None:
            allowed = [int(i.value) for i in v.declaredType.items]
            if value not in allowed:
                raise ScenarioError(f"{full} must be one of {[i.name for i in v.declaredType.items]} "
                                    f"or {allowed}, was {raw!r}")
        return value
    if v.type == "Boolean":
        if isinstance(raw, bool) or raw in (0, 1):
            return bool(raw)
        if text is not None and text.lower() in _TRUE + _FALSE:
            return text.lower() in _TRUE
        raise ScenarioError(f"{full} is a Boolean (true/false), was {raw!r}")
    return str(raw)


def parse_set(items):
    """``--set NAME=VALUE`` arguments -> ``{model_id: {variable: raw value}}``, names resolved."""
    out = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise ScenarioError(f"--set {item!r}: expected NAME=VALUE, e.g. arm_nmpc.horizon=25")
        for model, var in resolve_name(name.strip()):
            typed_value(model, var, value)  # fail here, naming the argument's value
            out.setdefault(model, {})[var] = value
    return out


def prepare(scenario, set_values=None):
    """The scenario with ``set_values`` ``{model_id: {variable: value}}`` applied on top of its own
    ``set`` table, every name and value the harness will give either FMU checked against its model
    description and typed, and the fields the checks read made to agree with what the FMUs get.

    The explicit value wins over the one the harness derives from the scenario: ``simulate`` applies
    ``scenario["set"]`` after the scenario's own parameters. So that the checks and plots use the
    values actually set, ``arm_nmpc.target_theta1/2`` becomes the ``target`` (convergence is measured
    to it), ``two_link_arm.theta1_0 .. omega2_0`` the start ``x0``, and every other controller
    parameter not derived by the harness (weights, limits, ``dt``, horizon, ...) enters the
    ``controller`` table (the cost and limit checks read it). Obstacles and arm parameters stay per
    FMU (a plant that differs from the controller's model is a model error to test): the clearance
    check is the plant's own output, and the plots draw the plant's circles.
    """
    sc = copy.deepcopy(_resolve(scenario))
    where = f"scenario {sc['name']!r}"
    sets = _merge(sc.get("set", {}), {ALIASES.get(m, m): v for m, v in (set_values or {}).items()})
    typed = {}
    for model, values in sets.items():
        if model not in MODELS:
            raise ScenarioError(f"{where}: set: unknown model {model!r}{_close(model, list(ALIASES))}")
        for name, raw in values.items():
            if name not in model_variables(model):
                raise ScenarioError(f"{where}: set: {model} has no variable {name!r}"
                                    f"{_close(name, model_variables(model))}")
            typed.setdefault(model, {})[name] = typed_value(model, name, raw)
    sc["set"] = typed
    for key, table in (("controller", sc["controller"]), ("arm", sc["arm"])):
        models = ["arm_nmpc"] if key == "controller" else list(MODELS)
        for name, value in table.items():
            for model in models:
                if name not in model_variables(model):
                    raise ScenarioError(f"{where}: {key}.{name} is not a variable of {model}"
                                        f"{_close(name, model_variables(model))}")
                typed_value(model, name, value)
    for model in MODELS:
        for name in obstacle_parameters(sc):
            if name not in model_variables(model):
                raise ScenarioError(f"{where}: {len(sc['obstacles'])} obstacles are more than {model} takes "
                                    f"(it has no {name!r})")
    for name, value in typed.get("arm_nmpc", {}).items():
        if name in ("target_theta1", "target_theta2"):
            sc["target"][int(name[-1]) - 1] = value
        elif (name not in DERIVED_BY_HARNESS and name not in STATE and name not in sc["arm"]
              and name not in obstacle_parameters(sc) and not name.startswith("obstacle")
              and model_variables("arm_nmpc")[name].causality == "parameter"):
            sc["controller"][name] = value
    for i, n in enumerate(STATE):
        if f"{n}_0" in typed.get("two_link_arm", {}):
            sc["x0"][i] = typed["two_link_arm"][f"{n}_0"]
    return sc


def describe_set(scenario):
    """The ``set`` values of a scenario as ``model.name=value`` words (empty when none)."""
    return " ".join(f"{m}.{n}={v}" for m, values in scenario.get("set", {}).items() for n, v in values.items())


def preflight(scenario, delay_compensation=False):
    """Give each FMU the scenario's parameters, then its ``set`` values one by one, and initialise it:
    a value an FMU refuses is a :class:`ScenarioError` that names it and quotes the FMU's log."""
    sc = scenario
    for model in MODELS:
        base = controller_parameters(sc, delay_compensation) if model == "arm_nmpc" else plant_parameters(sc)
        if model == "arm_nmpc":
            base.update(zip(STATE, sc["x0"]))
        inst = Slave(model, instance_name=f"check_{MODELS[model]}", logging_on=True)
        try:
            inst.fmu.setupExperiment(startTime=0.0)
            for source, values in (("from the scenario", base), ("set", overrides(sc, model))):
                for name, value in values.items():
                    try:
                        inst.set(**{name: value})
                    except Exception:  # noqa: BLE001 - fmpy raises a bare FMICallException on fmi2Error
                        raise ScenarioError(f"{model}.{name}={value} ({source}) refused by the FMU: "
                                            f"{_last_error(inst)}") from None
            try:
                inst.fmu.enterInitializationMode()
                inst.fmu.exitInitializationMode()
            except Exception:  # noqa: BLE001
                raise ScenarioError(f"{model} refused the parameters of scenario {sc['name']!r} at "
                                    f"initialisation: {_last_error(inst)}") from None
        finally:
            inst.close()


def _last_error(inst):
    """The FMU's last error line (else its last warning): the cause it gives for refusing."""
    for kinds in (("ERROR", "FATAL"), ("DISCARD", "WARNING")):
        lines = [m for s, _, m in inst.log if s in kinds]
        if lines:
            return lines[-1]
    return "(the FMU logged no cause)"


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
    """Progress on stderr: a one-line bar on a terminal, else a log line at every 10 % (a log file or
    a CI console gets no carriage returns)."""

    def __init__(self, label, total, enabled):
        self.label, self.total, self.enabled, self.shown = label, total, enabled, 0
        self.tty = enabled and sys.stderr.isatty()
        self.started = time.perf_counter()

    def update(self, done):
        if not self.enabled:
            return
        percent = 100 * done // max(self.total, 1)
        if self.tty and percent != self.shown:
            self.shown = percent
            bar = "#" * (percent // 4) + "." * (25 - percent // 4)
            sys.stderr.write(f"\r{self.label:<22} [{bar}] {percent:3d}%")
            sys.stderr.flush()
        elif not self.tty and percent // 10 != self.shown:
            self.shown = percent // 10
            wall = time.perf_counter() - self.started
            sys.stderr.write(f"{self.label}: {percent:3d}% ({done}/{self.total} steps, {wall:.1f} s)\n")
            sys.stderr.flush()

    def close(self):
        if self.tty:
            sys.stderr.write("\n")
            sys.stderr.flush()


def _controller_row(ctrl):
    values = dict(zip(CONTROLLER_REAL, ctrl.get(*CONTROLLER_REAL)))
    values.update(zip(CONTROLLER_INT, ctrl.get(*CONTROLLER_INT)))
    return values


NO_SOLVE = {**{n: math.nan for n in CONTROLLER_REAL}, "u1": 0.0, "u2": 0.0, "status": -1, "iterations": 0, "horizon_used": 0, "qp_iterations": 0}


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
        plant.initialize(**{**plant_parameters(sc), **overrides(sc, "two_link_arm")})
        x = plant.get(*STATE)
        ctrl.initialize(
            **{**controller_parameters(sc, delay_compensation), **dict(zip(STATE, x)), **overrides(sc, "arm_nmpc")}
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
        schedule = events(sc, dt)
        instance = {"arm_nmpc": ctrl, "two_link_arm": plant}

        def apply_events(k):
            for model, values in schedule.get(k, {}).items():
                inst = instance[model]
                inst.fmu.setReal([inst.vars[n].valueReference for n in values], [float(v) for v in values.values()])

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
                apply_events(k)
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
                apply_events(k)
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
    """e = x - x_target per row, angles wrapped to (-pi, pi] relative to the (final) target; shape (rows, 4)."""
    tg1, tg2 = final_target(scenario)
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
    ``first_feasible_time`` (first solve with status 0 or 1), ``target_reported`` (status 5 on some
    step and the controller's warning that the target is not reachable), ``target_unreachable_steps``
    (status 5), ``settled`` (at rest where it ends: |x - x_end| < tol, speeds in it, for the last
    second; what a reported target's substitute must come to).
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
    end = np.column_stack([wrap(data["theta1"] - data["theta1"][-1]), data["omega1"],
                           wrap(data["theta2"] - data["theta2"][-1]), data["omega2"]])
    last = t >= t[-1] - CONVERGENCE_HOLD - 1e-9
    settled = t[-1] - t[0] >= CONVERGENCE_HOLD - 1e-9 and bool(np.all(np.linalg.norm(end[last], axis=1) < CONVERGENCE_TOL))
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
    log = result.log if isinstance(result, Result) else []
    reported = bool(np.any(status == STATUS_TARGET_UNREACHABLE)) and any(
        s == "WARNING" and "is not reachable (status 5)" in m for _, s, _, m in log
    )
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
        "target_reported": reported,
        "target_unreachable_steps": int(np.sum(status == STATUS_TARGET_UNREACHABLE)),
        "settled": settled,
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
            "target_reported": chk["target_reported"],
            "settled": chk["settled"],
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


USAGE_NOTES = """\
scenario files (--scenarios FILE): the TOML form of scripts/scenarios.toml; a scenario is the
built-in [common] of scripts/scenarios.toml, then the file's [common] (optional), then its
[scenario.NAME], merged table by table. Only what differs from the defaults needs writing;
default (the first scenario), title, paper_claim, note, figure and expect are optional.

--set NAME=VALUE (repeatable), applied on top of the scenario and its own `set` table:
  NAME is arm_nmpc.VARIABLE or two_link_arm.VARIABLE (controller.VARIABLE and plant.VARIABLE
  also work), or a bare VARIABLE for every FMU that has it (--set M2=1.2 sets both models);
  any parameter or input start value, typed by the model description. The value set wins over
  the one the harness derives from the scenario, and the checks use it: arm_nmpc.target_theta1/2
  is the target convergence is measured to, two_link_arm.theta1_0 .. omega2_0 the start, the
  controller's weights and limits those of the cost and limit checks; the clearance check is
  the plant's own output, so two_link_arm.obstacle_* moves the obstacle the verdict uses while
  arm_nmpc.obstacle_* moves only the one the controller avoids.
  e.g. --scenario A_N20_Q15 --set arm_nmpc.horizon=25 --set two_link_arm.M2=1.2

exit status: 0 every outcome as expected, 1 a mismatch, 2 a user error (one line on stderr)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def check_stop_time(stop_time, scenario):
    """The number of steps of a run; a stop time that is not a positive multiple of dt is an error."""
    dt = scenario["controller"]["dt"]
    steps = round(stop_time / dt) if math.isfinite(stop_time) and dt > 0 else 0
    if steps < 1 or abs(steps * dt - stop_time) > 1e-9 * max(1.0, stop_time):
        raise ScenarioError(f"stop time {stop_time:g} s is not a positive multiple of dt = {dt:g} s "
                            f"(scenario {scenario['name']!r})")
    return steps


def delay_compensation_for(scenario, ordering):
    """The delay_compensation a run uses: an explicit ``set`` value, else on for Jacobi."""
    return bool(scenario["set"].get("arm_nmpc", {}).get("delay_compensation", ordering == "jacobi"))


def main(argv=None):
    parser = _Parser(prog="cosim.py", description=__doc__.splitlines()[0], epilog=USAGE_NOTES,
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", action="append", help="scenario name (repeatable; default: the default scenario)")
    parser.add_argument("--all", action="store_true", help="run every scenario")
    parser.add_argument("--list", action="store_true", help="list the scenarios and exit")
    parser.add_argument("--scenarios", metavar="FILE", type=Path, default=SCENARIOS,
                        help="scenario file (default: scripts/scenarios.toml)")
    parser.add_argument("--set", metavar="NAME=VALUE", action="append", default=[],
                        help="parameter or input start value of either FMU (repeatable; see below)")
    parser.add_argument("--stop-time", type=float, help="stop time [s] (default: the scenario's)")
    parser.add_argument("--ordering", choices=ORDERINGS, default="gauss-seidel")
    parser.add_argument("--plot", action=argparse.BooleanOptionalAction, default=True,
                        help="write the plots under target/results/<scenario>/ (default: on)")
    parser.add_argument("--gif", action="store_true", help="also write the animated arm.gif")
    parser.add_argument("--csv", metavar="PATH", help="write the trajectory (a directory when several scenarios run)")
    parser.add_argument("--markdown", metavar="PATH",
                        help="write the results table (default with --all of the project's scenarios, no --set: "
                             "target/results/README_table.md)")
    parser.add_argument("--no-progress", action="store_true",
                        help="no progress on stderr (a bar on a terminal, else a line every 10 %%)")
    args = parser.parse_args(argv)
    try:
        return _run(args)
    except ScenarioError as e:
        print(f"cosim.py: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:  # an output path that cannot be written
        print(f"cosim.py: error: cannot write {e.filename}: {e.strerror}", file=sys.stderr)
        return 2


def _run(args):
    scenarios, default = load_scenarios(args.scenarios)
    if args.list:
        for name, sc in scenarios.items():
            print(f"{name:<22} {sc['title']}{'  (default)' if name == default else ''}")
        return 0
    names = list(scenarios) if args.all else (args.scenario or [default])
    for n in names:
        if n not in scenarios:
            raise UnknownScenario(f"no scenario {n!r}{_close(n, scenarios)}; known: {', '.join(scenarios)}")
    set_values = parse_set(args.set)
    prepared = [prepare(scenarios[n], set_values) for n in names]
    for sc in prepared:
        check_stop_time(sc["stop_time"] if args.stop_time is None else args.stop_time, sc)
        preflight(sc, delay_compensation_for(sc, args.ordering))

    if args.plot or args.gif:
        import plots  # matplotlib only when plotting
    progress = not args.no_progress

    runs = []
    for sc in prepared:
        name = sc["name"]
        try:
            res = simulate(sc, stop_time=args.stop_time, ordering=args.ordering, progress=progress,
                           delay_compensation=delay_compensation_for(sc, args.ordering))
        except RuntimeError as e:
            raise ScenarioError(str(e).splitlines()[0] + _fmu_errors(str(e))) from None
        chk = checks(res, sc)
        bad = mismatches(chk, sc) if args.stop_time is None else []
        paths = []
        if args.plot:
            paths = plots.plot_run(res, RESULTS / name)
        if args.gif:
            paths.append(plots.animate(res, RESULTS / name / "arm.gif"))
        if args.csv:
            target = Path(args.csv) / f"{name}.csv" if len(prepared) > 1 else Path(args.csv)
            paths.append(write_csv(res, target))
        runs.append((sc, res, chk, bad, paths))
        for t, status, category, message in res.log:
            print(f"  {name} t={t:5.1f} [{status}] {category}: {message}", file=sys.stderr)

    print(table([(sc["name"], chk, bad) for sc, _, chk, bad, _ in runs]))
    for sc, *_ in runs:
        if describe_set(sc):
            print(f"{sc['name']}: with {describe_set(sc)}")
    for sc, res, _, _, paths in runs:
        for p in paths:
            print(f"{sc['name']}: {_shown(p)}")
    # the project's results table comes only from the project's own scenarios, as written
    own = Path(args.scenarios).resolve() == SCENARIOS.resolve() and not any(describe_set(sc) for sc in prepared)
    md = args.markdown or (RESULTS / "README_table.md" if args.all and own else None)
    if md:
        Path(md).parent.mkdir(parents=True, exist_ok=True)
        Path(md).write_text(markdown(runs, args.ordering))
        print(f"results table: {_shown(md)}")
    if args.stop_time is not None:
        print("(--stop-time given: expectations not checked)")
    return 1 if any(bad for *_, bad, _ in runs) else 0


def _fmu_errors(message):
    """'; FMU: <line>' for the last error line an FMU logged, quoted in a failed run's message."""
    lines = [ln for ln in message.splitlines() if ln.startswith(("[ERROR]", "[FATAL]"))]
    return f"; FMU: {lines[-1]}" if lines else ""


if __name__ == "__main__":
    sys.exit(main())
