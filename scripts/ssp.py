"""Package the closed loop as a portable SSP (System Structure and Parameterization 1.0) and run it with
two SSP importers: fmpy's SSP runner and libcosim's SSP loader (PyPI ``libcosimpy``).

``write_ssp(scenario)`` writes ``target/fmu/arm_nmpc_loop.ssp`` (``scripts/build_fmus.py`` writes the
default scenario's whenever it packages the FMUs, so ``./scripts/run`` and ``./scripts/test`` do):

- ``SystemStructure.ssd``: components ``controller`` = ``resources/arm_nmpc.fmu`` and ``plant`` =
  ``resources/two_link_arm.fmu``; connections ``plant.theta1 -> controller.theta1`` ... and
  ``controller.u1 -> plant.u1``, ``controller.u2 -> plant.u2``; the status and geometry outputs as
  unconnected output connectors, so that a master records them; a ``DefaultExperiment`` with the
  scenario's stop time and the OSP annotation ``FixedStepAlgorithm baseStepSize = dt`` (libcosim's
  step size).
- Per component a ``ParameterBinding`` to ``resources/<component>.ssv`` whose parameters carry the
  FMU's own variable names (``horizon``, ``theta1_0``): the scenario, the controller set up for a
  Jacobi master (``delay_compensation = true``, ``measurement_check = true``) and its measurement
  inputs set to ``x0`` (the state its first measurement is checked against).

What the two importers do with it (read from their sources):

- libcosim's ``ssp_loader`` (libcosimpy 0.0.6) applies each component's ``ParameterBindings`` (an SSV
  file or inline ``ParameterValues``, the component's own variable names) and reads no system-level
  binding. It honours the ``LinearTransformation`` of a connection and the OSP step-size annotation.
  It drops every FMI 2.0 Enumeration variable of an FMU (its ``fmi/v2/fmu.cpp`` logs "Enumeration
  variable type not supported ... will be ignored"), so it cannot set an Enumeration parameter:
  ``simulate_libcosim`` refuses an SSP whose Enumeration parameters differ from their start values
  (the default scenario's are the start values). The SSV files give Enumeration values as
  ``ssv:Integer`` and the connectors carry no Enumeration type, which libcosim would not parse.
  Its master is Jacobi; initialisation propagates the connections (the controller's init-time
  measurement is the plant's ``x0``) and exchanges once more after ``exitInitializationMode``, so the
  plant holds the controller's init-time command over ``[0, dt)``: the sequence of
  ``cosim.simulate(..., ordering="jacobi")``.
- fmpy 0.3.32's ``fmpy.ssp.simulate_ssp`` reads every binding but applies only its ``parameter_set``
  argument, by hierarchical name (``controller.horizon``), to each FMU after ``setupExperiment`` and
  before ``enterInitializationMode``. ``parameter_set(path)`` builds that set from the component
  bindings inside the SSP. fmpy sets a Boolean as ``value != 0.0`` while ``read_ssv`` leaves values as
  strings (``"false"`` would arrive as true): ``parameter_set`` converts them to bools.
  It is a Jacobi master that starts every connector at 0 and sets the inputs before every step, the
  first included: the plant holds ``u = 0`` over ``[0, dt)`` and the controller's first measurement is
  (0, 0, 0, 0), link 1 inside the obstacle. No SSP form avoids it: fmpy ignores connection
  transformations and SSP 1.0 connectors have no start values. The controller's measurement check
  rejects that measurement (status 4: no arm within the limits gets from ``x0``, set during
  initialisation, to 0 in one step) and plans from ``x0``; the next measurement follows from ``x0``
  and is accepted. ``cosim.simulate(..., ordering="jacobi", zero_start=True)`` reproduces this
  sequence. Every input connector must be connected (for an unconnected one fmpy reuses the previous
  connection's value or fails, FMPy #704). Row k of its result holds the values after the step from
  ``t_k`` (time label ``t_k``); there is no row for the initial state.

``simulate(path)`` runs the SSP with fmpy, ``simulate_libcosim(path)`` with libcosim; both return the
rows as a ``cosim.DTYPE`` array for ``cosim.checks``.
"""

import argparse
import math
import sys
import zipfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np
from fmpy.ssp.simulation import simulate_ssp
from fmpy.ssp.ssd import Parameter, ParameterSet, read_ssd

import cosim
from fmu_tools import FMU_DIR, fmu_path, routed_logs

SSP_PATH = FMU_DIR / "arm_nmpc_loop.ssp"
COMPONENTS = {"controller": "arm_nmpc", "plant": "two_link_arm"}
#: the parameter set of each component, inside the SSP
SSV = {element: f"resources/{element}.ssv" for element in COMPONENTS}
#: (start element, connector, end element): measurement and command
CONNECTIONS = [("plant", n, "controller") for n in cosim.STATE] + [("controller", n, "plant") for n in ("u1", "u2")]
#: unconnected outputs declared as connectors so that fmpy records them
RECORDED = {
    "plant": ("elbow_x", "elbow_y", "tip_x", "tip_y", "clearance", "energy"),
    "controller": tuple(n for n in cosim.CONTROLLER_OUTPUTS if n not in ("u1", "u2")),
}
STATUS_MEASUREMENT_REJECTED = 4
NS = (
    'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
    'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
    'xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations"'
)


def parameter_values(scenario, measurement_check=True):
    """{component: [(variable name, FMI type, value)]} of a scenario (its ``set`` values included), the
    controller set up for a Jacobi master."""
    per_component = {
        "controller": {
            **cosim.controller_parameters(scenario, delay_compensation=True),
            "measurement_check": bool(measurement_check),
            **dict(zip(cosim.STATE, scenario["x0"])),
            **cosim.overrides(scenario, "arm_nmpc"),
        },
        "plant": cosim.applied_parameters(scenario, "two_link_arm"),
    }
    out = {}
    for element, params in per_component.items():
        variables = cosim.model_variables(COMPONENTS[element])
        out[element] = []
        for name, value in params.items():
            if name not in variables:
                raise KeyError(f"{COMPONENTS[element]} has no variable {name!r}")
            out[element].append((name, variables[name].type, value))
    return out


def _ssv(name, values):
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        '<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
        f"version=\"1.0\" name={quoteattr(name)}>",
        "  <ssv:Parameters>",
    ]
    for pname, ftype, value in values:
        if ftype == "Real":
            text = repr(float(value))
        elif ftype in ("Integer", "Enumeration"):
            ftype, text = "Integer", str(int(value))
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
        "    <ssd:Elements>",
    ]
    for element, model_id in COMPONENTS.items():
        variables = cosim.model_variables(model_id)
        lines.append(
            f'      <ssd:Component name="{element}" type="application/x-fmu-sharedlibrary" '
            f'source="resources/{model_id}.fmu">'
        )
        lines.append("        <ssd:Connectors>")
        for name, kind in connectors[element]:
            ctype = "Integer" if variables[name].type == "Enumeration" else variables[name].type
            lines.append(f'          <ssd:Connector name="{name}" kind="{kind}"><ssc:{ctype}/></ssd:Connector>')
        lines += [
            "        </ssd:Connectors>",
            "        <ssd:ParameterBindings>",
            f'          <ssd:ParameterBinding source="{SSV[element]}"/>',
            "        </ssd:ParameterBindings>",
            "      </ssd:Component>",
        ]
    lines += ["    </ssd:Elements>", "    <ssd:Connections>"]
    for start, name, end in CONNECTIONS:
        lines.append(
            f'      <ssd:Connection startElement="{start}" startConnector="{name}" '
            f'endElement="{end}" endConnector="{name}"/>'
        )
    lines += [
        "    </ssd:Connections>",
        "  </ssd:System>",
        f'  <ssd:DefaultExperiment startTime="0.0" stopTime="{scenario["stop_time"]!r}">',
        "    <ssd:Annotations>",
        '      <ssc:Annotation type="com.opensimulationplatform">',
        f'        <osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="{scenario["controller"]["dt"]!r}"/></osp:Algorithm>',
        "      </ssc:Annotation>",
        "    </ssd:Annotations>",
        "  </ssd:DefaultExperiment>",
        "</ssd:SystemStructureDescription>",
        "",
    ]
    return "\n".join(lines)


def write_ssp(scenario=None, path=SSP_PATH, measurement_check=True):
    """Write the SSP of a scenario (name or dict; default: the default scenario); return its path."""
    sc = cosim._resolve(scenario)
    scheduled = cosim.events(sc, sc["controller"]["dt"])
    if scheduled:
        raise ValueError(f"scenario {sc['name']!r} changes inputs during the run (waypoints or target changes), "
                         "which an SSP, holding start values only, cannot express; an obstacle with a constant "
                         "velocity can")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".ssp.tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", _ssd(sc))
        for element, values in parameter_values(sc, measurement_check).items():
            z.writestr(SSV[element], _ssv(sc["name"], values))
        for model_id in COMPONENTS.values():
            z.write(fmu_path(model_id), f"resources/{model_id}.fmu")
    read_ssd(str(tmp))  # fmpy validates the SSD and the SSV files against the SSP 1.0 schema
    tmp.replace(path)
    return path


def parameter_set(path=SSP_PATH):
    """The component parameter sets inside the SSP as the one set fmpy's runner applies: names
    prefixed with the component (``controller.horizon``), Booleans as bools (fmpy tests
    ``value != 0.0``). Named after the scenario."""
    ssd = read_ssd(str(path))
    out = None
    for component in ssd.system.elements:
        for binding in component.parameterBindings:
            for ps in binding.parameterValues:
                out = out or ParameterSet(name=ps.name)
                if ps.name != out.name:
                    raise ValueError(f"{component.name}: parameter set {ps.name!r}, another component has {out.name!r}")
                for p in ps.parameters:
                    value = p.value
                    if p.type == "Boolean":
                        if value not in ("true", "false", "1", "0"):
                            raise ValueError(f"{component.name}.{p.name}: Boolean must be true or false, was {value!r}")
                        value = value in ("true", "1")
                    out.parameters.append(Parameter(name=f"{component.name}.{p.name}", type=p.type, value=value))
    if out is None:
        raise ValueError(f"{path}: no parameter binding")
    return out


def simulate(path=SSP_PATH, stop_time=None, step_size=None):
    """Run the SSP with fmpy.ssp.simulate_ssp; return fmpy's result, the same rows as a cosim array,
    the scenario, and each component's log lines ({"controller": [(status, category, message)], ...}).

    The cosim array (``cosim.DTYPE``) has one row per step with the values at the step's end
    (time = t_k + dt), so row k matches row k + 1 of ``cosim.simulate(..., "jacobi", zero_start=True)``.
    """
    ps = parameter_set(path)
    sc = cosim.get_scenario(ps.name)  # the parameter sets are named after their scenario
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


def simulate_libcosim(path=SSP_PATH, stop_time=None):
    """Run the SSP with libcosim's SSP loader (its step size from the SSP's OSP annotation); return
    the rows as a cosim array (row k: the values after the step from t_k, time = t_k + dt), the
    scenario, and every parameter libcosim knows as the FMUs report it at the end
    ({"controller.horizon": 20, ...}). Refuses an SSP with an Enumeration parameter (which libcosim
    ignores) away from its start value."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    sc = cosim.get_scenario(parameter_set(path).name)
    stop_time = sc["stop_time"] if stop_time is None else stop_time
    steps = int(round(stop_time / sc["controller"]["dt"]))
    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_ssp_file(str(path))
    observer = CosimObserver.create_last_value()
    if not execution.add_observer(observer):
        raise RuntimeError("libcosim refused the observer")
    index, refs = {}, {}
    for element in COMPONENTS:
        index[element] = execution.slave_index_from_instance_name(element)
        if index[element] is None:
            raise RuntimeError(f"libcosim loaded no component {element!r}")
        refs[element] = {v.name.decode(): v.reference for v in execution.slave_variables(index[element])}
    params = parameter_set(path).parameters
    unapplied = []
    for p in params:
        element, name = p.name.split(".", 1)
        if name not in refs[element]:
            start = cosim.model_variables(COMPONENTS[element])[name].start
            if start is None or int(start) != int(p.value):
                unapplied.append(f"{p.name} = {p.value} (start {start})")
    if unapplied:
        raise ValueError(f"libcosim ignores Enumeration variables, so it would not apply {', '.join(unapplied)}")
    columns = [("plant", n) for n in cosim.PLANT_OUTPUTS] + [("controller", n) for n in cosim.CONTROLLER_REAL]
    data = np.zeros(steps, dtype=cosim.DTYPE)
    for k in range(steps):
        if not execution.step(1):
            raise RuntimeError(f"libcosim step {k} failed")
        data["time"][k] = execution.status().current_time * 1e-9
        for element in COMPONENTS:
            names = [n for e, n in columns if e == element]
            for name, value in zip(names, observer.last_real_values(index[element], [refs[element][n] for n in names])):
                data[name][k] = value
        ints = observer.last_integer_values(index["controller"], [refs["controller"][n] for n in cosim.CONTROLLER_INT])
        for name, value in zip(cosim.CONTROLLER_INT, ints):
            data[name][k] = value
    read = {
        "Real": observer.last_real_values,
        "Integer": observer.last_integer_values,
        "Boolean": observer.last_boolean_values,
    }
    applied = {}
    for p in params:
        element, name = p.name.split(".", 1)
        if name in refs[element]:
            applied[p.name] = read[p.type](index[element], [refs[element][name]])[0]
    return data, sc, applied


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", help="scenario name (default: the default scenario)")
    parser.add_argument("--run", action="store_true", help="also run it with fmpy and libcosim and print the checks")
    args = parser.parse_args()
    path = write_ssp(args.scenario)
    print(f"wrote {path}")
    if args.run:
        _, data, sc, logs = simulate(path)
        for status, category, message in logs["controller"]:
            if status != "OK" or category == "logNmpcStatus":
                print(f"  controller [{status}] {category}: {message}", file=sys.stderr)
        rows = []
        for label, d in (("fmpy SSP", data), ("libcosim SSP", simulate_libcosim(path)[0])):
            chk = cosim.checks(d, sc)
            rows.append((f"{sc['name']} ({label})", chk, cosim.mismatches(chk, sc)))
        print(cosim.table(rows))
        return 1 if any(bad for _, _, bad in rows) else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
