"""Package the closed loop as an SSP (System Structure and Parameterization 1.0) and run it with fmpy.

``write_ssp(scenario)`` writes ``target/fmu/arm_nmpc_loop.ssp``: ``SystemStructure.ssd`` (components
``controller`` = resources/arm_nmpc.fmu and ``plant`` = resources/two_link_arm.fmu, connections
``controller.u1 -> plant.u1`` ... and ``plant.theta1 -> controller.theta1`` ..., the status and geometry
outputs as unconnected connectors so that a master records them) and the scenario's parameters in
``resources/arm_nmpc_loop.ssv``, bound at the system level with hierarchical names
(``controller.horizon``, ``plant.theta1_0``). ``simulate(path)`` runs it with
``fmpy.ssp.simulate_ssp``.

What fmpy 0.3.32's ``fmpy.ssp.simulate_ssp`` does (read from its source, ``fmpy/ssp/simulation.py``):

- It reads the SSD's parameter bindings but never applies them: only its ``parameter_set`` argument
  is applied, to each FMU after ``setupExperiment`` and before ``enterInitializationMode``. So the
  parameter set is passed explicitly (``parameter_set(path)``).
- It sets a Boolean as ``value != 0.0``, and ``read_ssv`` leaves values as strings, so ``"false"``
  would arrive as true. ``parameter_set`` converts Boolean values to Python bools, which works.
- It is a Jacobi master: each step sets every FMU's inputs from the values exchanged at the previous
  point, steps all FMUs, then exchanges. Hence ``delay_compensation = true`` in the parameter set.
- It starts every connector at 0.0, and sets the inputs before every step, the first included: the
  plant gets u = 0 over [0, dt) and the controller's first step sees the measurement 0 (link 1 along
  +x, inside the obstacle). The parameter set also gives the controller's inputs the scenario's x0,
  but that reaches only its init-time solve, which fmpy never applies. The bogus first measurement
  cannot be avoided from the SSP: fmpy ignores connection transformations and has no connector start
  values. ``cosim.simulate(..., ordering="jacobi", zero_start=True)`` reproduces this sequence exactly.
  Measured on the default scenario: that first command is (-10, +10) N m, applied over [dt, 2 dt);
  it starts link 1 clockwise at the unstable top (-2 rad/s), |u| <= 10 N m cannot stop the fall, and
  the arm falls clockwise through the obstacle (clearance -0.400 m at 1.1 s) and does not converge.
  The same loop under a master that exchanges after initialisation (``cosim`` Jacobi) matches the
  Gauss-Seidel loop to ~1e-7. (Upstream: FMPy issue #699, input start values ignored.)
- Every input connector must be connected: for an unconnected one ``get_connections`` reuses the
  previous connection's start (or fails, FMPy #704). Unconnected outputs are fine and get recorded.
- Row k of its result holds the connector values after the step from t_k (time label t_k, values at
  t_k + dt); there is no row for the initial state. Time is accumulated (t += dt).
"""

import argparse
import sys
import zipfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np
from fmpy import read_model_description
from fmpy.ssp.simulation import simulate_ssp
from fmpy.ssp.ssd import read_ssd, read_ssv

import cosim
from fmu_tools import FMU_DIR, fmu_path, routed_logs

SSP_PATH = FMU_DIR / "arm_nmpc_loop.ssp"
SSV = "resources/arm_nmpc_loop.ssv"
COMPONENTS = {"controller": "arm_nmpc", "plant": "two_link_arm"}
#: (start element, connector, end element): measurement and command
CONNECTIONS = [("plant", n, "controller") for n in cosim.STATE] + [("controller", n, "plant") for n in ("u1", "u2")]
#: unconnected outputs declared as connectors so that fmpy records them
RECORDED = {
    "plant": ("elbow_x", "elbow_y", "tip_x", "tip_y", "clearance", "energy"),
    "controller": tuple(n for n in cosim.CONTROLLER_OUTPUTS if n not in ("u1", "u2")),
}
NS = (
    'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
    'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"'
)


def _variables(model_id):
    return {v.name: v for v in read_model_description(str(fmu_path(model_id))).modelVariables}


def parameter_values(scenario, delay_compensation=True):
    """[(hierarchical name, FMI type, value)] of the scenario for both components."""
    per_component = {
        "controller": {
            **cosim.controller_parameters(scenario, delay_compensation),
            **dict(zip(cosim.STATE, scenario["x0"])),
        },
        "plant": cosim.plant_parameters(scenario),
    }
    out = []
    for element, params in per_component.items():
        variables = _variables(COMPONENTS[element])
        for name, value in params.items():
            if name not in variables:
                raise KeyError(f"{COMPONENTS[element]} has no variable {name!r}")
            out.append((f"{element}.{name}", variables[name].type.replace("Enumeration", "Integer"), value))
    return out


def _ssv(name, values):
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        '<ssv:ParameterSet xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
        f'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" version="1.0" name={quoteattr(name)}>',
        "  <ssv:Parameters>",
    ]
    for pname, ftype, value in values:
        if ftype == "Real":
            text = repr(float(value))
        elif ftype == "Integer":
            text = str(int(value))
        elif ftype == "Boolean":
            text = "true" if value else "false"
        else:
            raise ValueError(f"{pname}: unsupported type {ftype}")
        lines.append(f'    <ssv:Parameter name={quoteattr(pname)}><ssv:{ftype} value="{text}"/></ssv:Parameter>')
    lines += ["  </ssv:Parameters>", "</ssv:ParameterSet>", ""]
    return "\n".join(lines)


def _ssd(scenario):
    connectors = {e: [] for e in COMPONENTS}
    for start, name, end in CONNECTIONS:
        connectors[start].append((name, "output"))
        connectors[end].append((name, "input"))
    for element, names in RECORDED.items():
        connectors[element] += [(n, "output") for n in names]
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<ssd:SystemStructureDescription {NS} version="1.0" name="arm_nmpc_loop">',
        f'  <ssd:System name="loop" description={quoteattr("arm_nmpc closed loop: " + scenario["name"])}>',
        "    <ssd:ParameterBindings>",
        f'      <ssd:ParameterBinding source="{SSV}"/>',
        "    </ssd:ParameterBindings>",
        "    <ssd:Elements>",
    ]
    for element, model_id in COMPONENTS.items():
        variables = _variables(model_id)
        lines.append(
            f'      <ssd:Component name="{element}" type="application/x-fmu-sharedlibrary" '
            f'source="resources/{model_id}.fmu">'
        )
        lines.append("        <ssd:Connectors>")
        for name, kind in connectors[element]:
            lines.append(f'          <ssd:Connector name="{name}" kind="{kind}"><ssc:{variables[name].type}/></ssd:Connector>')
        lines += ["        </ssd:Connectors>", "      </ssd:Component>"]
    lines += ["    </ssd:Elements>", "    <ssd:Connections>"]
    for start, name, end in CONNECTIONS:
        lines.append(
            f'      <ssd:Connection startElement="{start}" startConnector="{name}" '
            f'endElement="{end}" endConnector="{name}"/>'
        )
    lines += [
        "    </ssd:Connections>",
        "  </ssd:System>",
        f'  <ssd:DefaultExperiment startTime="0.0" stopTime="{scenario["stop_time"]!r}"/>',
        "</ssd:SystemStructureDescription>",
        "",
    ]
    return "\n".join(lines)


def write_ssp(scenario=None, path=SSP_PATH):
    """Write the SSP of a scenario (name or dict; default: the default scenario); return its path."""
    sc = cosim._resolve(scenario)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".ssp.tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", _ssd(sc))
        z.writestr(SSV, _ssv(sc["name"], parameter_values(sc)))
        for model_id in COMPONENTS.values():
            z.write(fmu_path(model_id), f"resources/{model_id}.fmu")
    tmp.replace(path)
    read_ssd(str(path))  # fmpy validates against the SSP 1.0 schema and raises on a bad file
    return path


def parameter_set(path=SSP_PATH):
    """The SSP's parameter set as fmpy wants it, Booleans converted (fmpy tests ``value != 0.0``)."""
    ps = read_ssv(str(path), resource=SSV)
    for p in ps.parameters:
        if p.type == "Boolean":
            if p.value not in ("true", "false", "1", "0"):
                raise ValueError(f"{p.name}: Boolean value must be true or false, was {p.value!r}")
            p.value = p.value in ("true", "1")
    return ps


def simulate(path=SSP_PATH, stop_time=None, step_size=None):
    """Run the SSP with fmpy.ssp.simulate_ssp; return fmpy's result, the same rows as a cosim array,
    the scenario, and each component's log lines ({"controller": [(status, category, message)], ...}).

    The cosim array (``cosim.DTYPE``) has one row per step with the values at the step's end
    (time = t_k + dt), so row k matches row k + 1 of ``cosim.simulate(..., "jacobi", zero_start=True)``.
    """
    ps = parameter_set(path)
    sc = cosim.get_scenario(ps.name)  # the parameter set is named after its scenario
    stop_time = sc["stop_time"] if stop_time is None else stop_time
    step_size = sc["controller"]["dt"] if step_size is None else step_size
    # fmpy instantiates the components under their names with its own callbacks
    with routed_logs(COMPONENTS) as logs:
        raw = simulate_ssp(str(path), stop_time=stop_time, step_size=step_size, parameter_set=ps)
    data = np.zeros(len(raw), dtype=cosim.DTYPE)
    data["time"] = raw["time"] + step_size
    for name in cosim.PLANT_OUTPUTS:
        data[name] = raw[f"plant.{name}"]
    for name in cosim.CONTROLLER_OUTPUTS:
        data[name] = raw[f"controller.{name}"]
    return raw, data, sc, logs


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", help="scenario name (default: the default scenario)")
    parser.add_argument("--run", action="store_true", help="also run it with fmpy.ssp.simulate_ssp and print the checks")
    args = parser.parse_args()
    path = write_ssp(args.scenario)
    print(f"wrote {path}")
    if args.run:
        _, data, sc, logs = simulate(path)
        for status, category, message in logs["controller"]:
            print(f"  controller [{status}] {category}: {message}", file=sys.stderr)
        chk = cosim.checks(data, sc)
        bad = cosim.mismatches(chk, sc)
        print(cosim.table([(sc["name"] + " (fmpy SSP)", chk, bad)]))
        return 1 if bad else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
