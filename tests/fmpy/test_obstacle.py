"""scripts/obstacle.py, the scripts' one obstacle helper, against the real FMUs: its names are the
FMUs' obstacle variables, and its clearance is the plant's own ``clearance`` output."""

import math

import cosim
import numpy as np
import obstacle
import pytest
from fmu_tools import Slave


@pytest.mark.parametrize("model", ["arm_nmpc", "two_link_arm"])
def test_names_are_the_obstacle_variables_of_both_fmus(model):
    variables = cosim.model_variables(model)
    names = [obstacle.name(i, c) for i in range(obstacle.MAX_OBSTACLES) for c in obstacle.COMPONENTS]
    assert all(n in variables for n in names)
    assert obstacle.name(obstacle.MAX_OBSTACLES, "x") not in variables
    refs = [variables[n].valueReference for n in names]
    assert refs == list(range(refs[0], refs[0] + len(refs)))
    assert int(variables["obstacle_count"].max) == obstacle.MAX_OBSTACLES


@pytest.mark.parametrize("convention", [0, 1])
def test_clearance_is_the_plants_own(convention):
    rng = np.random.default_rng(20)
    circles = [(0.75, 0.0, 0.4), (-0.6, 1.1, 0.3), (0.2, -1.5, 0.5)]
    for _ in range(12):
        x = [rng.uniform(-math.pi, math.pi), 0.0, rng.uniform(-math.pi, math.pi), 0.0]
        params = {"L1": 1.2, "L2": 0.7, "convention": convention, **obstacle.parameters(circles)}
        params.update({f"{n}_0": v for n, v in zip(cosim.STATE, x)})
        with Slave("two_link_arm") as p:
            p.initialize(**params)
            plant = p.get("clearance")
        ours = obstacle.clearance(x, circles, 1.2, 0.7, relative=convention == 1)[0]
        assert ours == pytest.approx(plant, abs=1e-12)
        assert obstacle.from_parameters(params) == circles
