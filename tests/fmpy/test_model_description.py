"""The model descriptions of both FMUs say what the binaries do, checked on the packaged FMUs through
fmpy: every declared ``[min, max]`` is exactly what the FMU accepts (min and max accepted, the next
value beyond refused with fmi2Error and a log line naming the variable), the values the FMU refuses
lie outside the declared ranges, every Enumeration item is accepted and the next integer refused, the
plant's initial outputs depend on nothing but what its ``InitialUnknowns`` list, every Real has a
unit, and the packaged description carries its author, licence, version and generation date."""

import math
import re
import tomllib
import zipfile

import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmu_tools import ROOT, Slave, fmu_path
from generation_date import source_date

FMI2_ERROR = 3
MODELS = ("arm_nmpc", "two_link_arm")
#: active obstacles need a radius > 0: the declared min 0 is for the inactive slots (see the report)
OPEN_MIN = {"obstacle_r"}
#: every slot a valid circle (away from the arm), so that any obstacle_count is a complete setting
ALL_SLOTS = {
    f"obstacle{i}_{c}": v for i in range(2, 9) for c, v in (("x", -5.0), ("y", 2.0 * i), ("r", 0.1))
}


@pytest.fixture(scope="module", params=MODELS)
def slave(request):
    """One instance per model, reset before every attempt (unpacking the FMU per attempt is slow)."""
    with Slave(request.param) as s:
        yield s


def attempt(slave, **values):
    """Reset, set ``values`` in Initialization Mode and leave it. None if the FMU accepted them, else
    the log of the refusal, which must have come as fmi2Error."""
    slave.fmu.reset()
    slave.log.clear()
    slave.fmu.setupExperiment(startTime=0.0)
    slave.fmu.enterInitializationMode()
    try:
        slave.set(**values)
        slave.fmu.exitInitializationMode()
    except FMICallException as e:
        assert e.status == FMI2_ERROR, (values, e)
        return slave.messages()
    return None


def bounded(slave):
    """The variables with a declared min or max, and the Enumerations."""
    ranged = [v for v in slave.md.modelVariables if v.type != "Enumeration" and (v.min is not None or v.max is not None)]
    enums = [v for v in slave.md.modelVariables if v.type == "Enumeration"]
    return ranged, enums


def beyond(v, bound, direction):
    """The next value past ``bound`` (the next float, or the next integer)."""
    if v.type == "Integer":
        return int(bound) + direction
    return math.nextafter(float(bound), direction * math.inf)


def value(v, bound):
    return int(bound) if v.type == "Integer" else float(bound)


def test_every_declared_bound_is_accepted_and_the_next_value_refused_by_name(slave):
    ranged, _ = bounded(slave)
    assert len(ranged) >= 20
    for v in ranged:
        for bound, direction in ((v.min, -1), (v.max, +1)):
            assert bound is not None, f"{v.name}: declare both min and max"
            context = ALL_SLOTS if v.name == "obstacle_count" else {}
            log = attempt(slave, **context, **{v.name: value(v, bound)})
            if v.name in OPEN_MIN and direction < 0:
                # an active obstacle's radius 0 is refused; the declared min is an inactive slot's
                assert log is not None and v.name in log, log
                assert attempt(slave, obstacle_count=0, **{v.name: value(v, bound)}) is None
            else:
                assert log is None, f"{v.name} = {bound} is declared but refused:\n{log}"
            past = beyond(v, bound, direction)
            log = attempt(slave, **context, **{v.name: past})
            assert log is not None, f"{v.name} = {past!r} is outside [{v.min}, {v.max}] but accepted"
            assert v.name in log, log


def test_every_enumeration_item_is_accepted_and_the_next_integer_refused(slave):
    _, enums = bounded(slave)
    assert {v.name for v in enums} >= {"convention"}
    for v in enums:
        items = v.declaredType.items
        values = sorted(int(i.value) for i in items)
        assert values == list(range(values[0], values[0] + len(values))), v.name
        assert all(i.name for i in items), v.name
        assert int(v.start) in values
        for x in values:
            assert attempt(slave, **{v.name: x}) is None, f"{v.name} = {x}: {slave.messages()}"
        for x in (values[0] - 1, values[-1] + 1):
            log = attempt(slave, **{v.name: x})
            assert log is not None and v.name in log, (v.name, x, log)


REFUSED = {
    "arm_nmpc": [
        ("horizon", 0),
        ("horizon", -3),
        ("horizon", 1001),
        ("obstacle_count", 9),
        ("obstacle_count", -1),
        ("max_iterations", 0),
        ("epsilon", -0.1),
        ("q1", -1.0),
        ("q4", 1e300),
        ("r2", 0.0),
        ("u1_max", float("inf")),
        ("omega2_max", -5.0),
        ("dt", 0.0),
        ("dt", 11.0),
        ("L1", 1e300),
        ("M2", -1.0),
        ("M1", 0.0),
        ("g", -9.81),
        ("target_theta1", 1e5),
        ("time_limit", -1.0),
        ("clearance_margin", -0.01),
        ("obstacle_x", -5e3),
        ("obstacle3_y", 2e3),
        ("obstacle8_r", -1.0),
    ],
    "two_link_arm": [
        ("L1", 0.0),
        ("L2", 1e300),
        ("M1", -1.0),
        ("g", -1.0),
        ("damping1", -0.5),
        ("theta1_0", float("inf")),
        ("omega1_0", 1e6),
        ("max_substep", 1e-300),
        ("max_substep", 2.0),
        ("u1_saturation", -1.0),
        ("u2_saturation", float("inf")),
        ("obstacle_count", 9),
        ("obstacle_x", 1e6),
        ("obstacle2_r", -0.2),
    ],
}


def test_values_the_fmu_refuses_are_outside_the_declared_range(slave):
    model = slave.md.coSimulation.modelIdentifier
    for name, x in REFUSED[model]:
        log = attempt(slave, **{name: x})
        assert log is not None and name in log, (name, x, log)
        v = slave.vars[name]
        inside = (v.min is None or float(v.min) <= x) and (v.max is None or x <= float(v.max))
        assert not inside, f"{name} = {x} is refused but inside the declared [{v.min}, {v.max}]"


def initial_outputs(slave, **values):
    assert attempt(slave, **values) is None, slave.messages()
    outputs = [v.name for v in slave.md.modelVariables if v.causality == "output"]
    return dict(zip(outputs, slave.get(*outputs)))


#: a valid value different from the start, per known of the plant
def perturbed(v):
    if v.name == "obstacle_count":
        return 0
    if v.name == "convention":
        return 1
    if v.name.endswith("_r"):
        return 0.25  # obstacle 1 smaller, inactive slots a harmless circle
    start = float(v.start)
    return start + 0.3 if v.name.endswith(("_x", "_y")) or start == 0 else start * 0.8


def test_plant_initial_outputs_depend_only_on_the_declared_knowns():
    """Changing a known that an initial unknown does not list leaves that output unchanged (bit for
    bit) at the end of initialisation; no output lists u1 or u2, so a master sees no loop."""
    with Slave("two_link_arm") as p:
        unknowns = {u.variable.name: {d.name for d in u.dependencies} for u in p.md.initialUnknowns}
        assert set(unknowns) == {v.name for v in p.md.modelVariables if v.causality == "output"}
        assert all(not ({"u1", "u2"} & deps) for deps in unknowns.values()), unknowns
        base = initial_outputs(p)
        knowns = [v for v in p.md.modelVariables if v.causality in ("input", "parameter")]
        for k in knowns:
            changed = initial_outputs(p, **{k.name: perturbed(k)})
            for out, deps in unknowns.items():
                if k.name not in deps:
                    assert changed[out] == base[out], f"{out} changes with {k.name}, which it does not list"
        # the lists are not empty for nothing: each dependency of the pose and energy is real
        assert initial_outputs(p, theta1_0=0.3)["tip_x"] != base["tip_x"]
        assert initial_outputs(p, M2=2.0)["energy"] != base["energy"]


def test_controller_initial_outputs_list_the_measurement_they_are_solved_from():
    with Slave("arm_nmpc") as c:
        unknowns = {u.variable.name: {d.name for d in u.dependencies} for u in c.md.initialUnknowns}
        assert all({"theta1", "omega1", "theta2", "omega2"} <= deps for deps in unknowns.values())
        base = initial_outputs(c, q1=15.0, q3=15.0)
        moved = initial_outputs(c, q1=15.0, q3=15.0, omega1=1.0)
        assert moved["u1"] != base["u1"]
        for u in c.md.outputs:
            assert u.dependencies == [], u.variable.name  # computed in doStep: no direct feedthrough


@pytest.mark.parametrize("model", MODELS)
def test_every_real_has_a_unit_and_descriptions_reference_only_the_fmu(model):
    md = read_model_description(str(fmu_path(model)))
    units = {u.name for u in md.unitDefinitions}
    for v in md.modelVariables:
        if v.type == "Real":
            assert v.unit in units, f"{v.name} has no declared unit"
        assert "DESIGN" not in (v.description or ""), v.name
    assert "1" in units or model == "two_link_arm"


def test_status_lists_its_codes():
    md = read_model_description(str(fmu_path("arm_nmpc")))
    status = next(v for v in md.modelVariables if v.name == "status")
    for code in range(6):
        assert re.search(rf"\b{code} \w", status.description), (code, status.description)


@pytest.mark.parametrize("model", MODELS)
def test_packaged_description_has_author_licence_version_and_the_commit_date(model):
    with zipfile.ZipFile(fmu_path(model)) as z:
        packaged = z.read("modelDescription.xml").decode()
    committed = (ROOT / "modelDescription" / f"{model}.xml").read_text()
    assert packaged == committed.replace(
        'generationTool="arm_nmpc"', f'generationTool="arm_nmpc" generationDateAndTime="{source_date()}"'
    )
    md = read_model_description(str(fmu_path(model)))
    cargo = tomllib.loads((ROOT / "Cargo.toml").read_text())["workspace"]["package"]
    assert md.version == cargo["version"]
    assert md.license == cargo["license"]
    assert md.author and md.copyright and md.generationDateAndTime == source_date()
