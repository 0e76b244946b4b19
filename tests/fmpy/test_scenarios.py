"""Every scenario of scripts/scenarios.toml through the real FMUs (Gauss-Seidel): its expected outcome
holds, the torques stay within their limits, and no obstacle is touched unless the scenario removed
the constraints."""

import math

import cosim
import pytest

SCENARIOS, DEFAULT = cosim.load_scenarios()


@pytest.fixture(scope="module", params=list(SCENARIOS))
def run(request):
    sc = SCENARIOS[request.param]
    res = cosim.simulate(sc)
    return sc, res, cosim.checks(res, sc)


def test_default_scenario_is_the_papers_fig7_case():
    sc = SCENARIOS[DEFAULT]
    assert DEFAULT == "A_N20_Q15"
    assert (sc["controller"]["approach"], sc["controller"]["horizon"]) == (0, 20)
    assert [sc["controller"][k] for k in ("q1", "q2", "q3", "q4", "r1", "r2")] == [15, 0, 15, 0, 2, 1]


def test_the_paper_scenarios_name_the_papers_tuning_and_the_suite_runs_on_the_fmus():
    defaults = cosim.fmu_tuning()
    suite = [sc for name, sc in SCENARIOS.items() if name.startswith("task_")]
    assert len(suite) >= 8
    for sc in SCENARIOS.values():
        ctl = sc["controller"]
        if sc["name"].startswith("task_"):
            assert {k: ctl[k] for k in defaults} == defaults, sc["name"]
        else:
            # every other scenario runs the paper's input cost and R, whatever the FMU's defaults
            assert set(cosim.TUNING_READ) <= set(ctl), sc["name"]
            assert (ctl["input_cost"], ctl["r1"], ctl["r2"], ctl["max_iterations"], ctl["max_qp_iterations"]) == (
                1, 2.0, 1.0, 100, 0), sc["name"]
    # the FMU's defaults are not the paper's Q, with which approach A never leaves the top
    assert [defaults[k] for k in ("q1", "q2", "q3", "q4")] != [1.0, 0.0, 1.0, 0.0]
    assert (defaults["input_cost"], defaults["horizon"], defaults["max_iterations"]) == (0, 30, 30)
    assert defaults["max_qp_iterations"] > 0, "the FMU bounds a step's interior-point iterations by default"


def test_an_unreachable_target_is_reported_at_initialisation(run):
    sc, res, chk = run
    if not sc["expect"].get("target_reported"):
        assert chk["target_unreachable_steps"] == 0, sc["name"]
        return
    first = [m for t, status, _, m in res.log if t == 0.0 and status == "WARNING"]
    assert any("is not reachable (status 5)" in m for m in first), res.log[:3]
    reason = "inside obstacle" if "in_obstacle" in sc["name"] else "cannot be held"
    assert any(reason in m for m in first), first
    # every step says so
    assert chk["target_unreachable_steps"] == len(res.data), sc["name"]


def test_every_scenario_states_claim_note_and_expectation():
    for name, sc in SCENARIOS.items():
        assert sc["paper_claim"].strip() and sc["note"].strip(), name
        assert set(sc["expect"]) - {"u_within_limits"}, f"{name} expects nothing of its own"


def test_outcome_matches_expectation(run):
    sc, res, chk = run
    assert len(res.data) == round(sc["stop_time"] / sc["controller"]["dt"]) + 1
    bad = cosim.mismatches(chk, sc)
    assert not bad, f"{sc['name']}: {bad}\n{cosim.table([(sc['name'], chk, bad)])}"


def test_torques_within_limits(run):
    sc, _, chk = run
    for got, lim in zip(chk["max_abs_u"], chk["u_max"]):
        assert got <= lim * (1 + 1e-9), f"{sc['name']}: |u| = {got} > {lim}"


def test_clearance_nonnegative_unless_constraints_removed(run):
    sc, _, chk = run
    if sc["controller"]["state_constraints"]:
        assert chk["min_clearance"] >= 0.0, f"{sc['name']}: clearance < 0 at {chk['negative_clearance']}"
    else:
        # the plant keeps its obstacle: the unconstrained arm is expected to pass through it
        assert chk["min_clearance"] < 0.0 and chk["negative_clearance"]


def test_converged_runs_end_at_the_reachable_goal(run):
    sc, res, chk = run
    paper = SCENARIOS[DEFAULT]
    # the target the run ends at: the last of a target sequence
    target = list(cosim.final_target(sc))
    paper_task = target == list(paper["target"]) and sc["x0"] == paper["x0"]
    if not chk["converged"] or not paper_task:
        return
    d = res.data[-1]
    # the paper's task: counter-clockwise through pi: theta1 ends at target + 2 pi k with k != 0 (DESIGN.md section 2)
    k = (d["theta1"] - target[0]) / (2 * math.pi)
    assert abs(k - round(k)) < 0.01 and round(k) != 0, f"{sc['name']}: theta1 ended at {d['theta1']}"


def test_an_infeasible_start_is_logged_by_the_controller(run):
    sc, res, chk = run
    if not chk["infeasible_at_start"]:
        return
    first = [m for t, status, _, m in res.log if t == 0.0 and status == "WARNING"]
    assert first and "status 2" in first[0], res.log[:3]


@pytest.mark.parametrize("name", ["B_N10_eps0.01", "task_target_in_obstacle", "task_two_obstacles"])
def test_two_runs_through_the_fmus_give_identical_outputs(name):
    # The default budget counts iterations only, so infeasible and hopeless steps too take the same
    # path whatever the machine's load; only the measured solve time may differ.
    sc = SCENARIOS[name]
    assert "time_limit" not in sc["controller"] and "time_limit" not in sc.get("set", {}).get("arm_nmpc", {})
    a, b = (cosim.simulate(sc, stop_time=6.0) for _ in range(2))
    fields = [f for f in a.data.dtype.names if f != "solve_time"]
    assert "status" in fields and "u1" in fields and "clearance" in fields
    for f in fields:
        assert a.data[f].tobytes() == b.data[f].tobytes(), f"{name}: {f} differs"
    assert [m for _, _, _, m in a.log] == [m for _, _, _, m in b.log]
