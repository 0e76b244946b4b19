"""The co-simulation master of scripts/cosim.py: its sequences (Gauss-Seidel, Jacobi with delay
compensation) on the real FMUs, the checks on hand-made trajectories, the report and the plots."""

import math

import cosim
import numpy as np
import pytest

SCENARIOS, DEFAULT = cosim.load_scenarios()
CONVERGING = [n for n, sc in SCENARIOS.items() if sc["expect"].get("converged")]
TARGET = -math.pi / 2
GOAL = TARGET + 2 * math.pi  # the reachable representative (counter-clockwise)


def trajectory(theta1, theta2=None, omega=0.0, u=0.0, clearance=0.3, status=0, dt=0.1, scenario=None):
    """A hand-made result array: angles given per row, speeds and torques constant."""
    theta1 = np.asarray(theta1, dtype=float)
    d = np.zeros(len(theta1), dtype=cosim.DTYPE)
    d["time"] = dt * np.arange(len(theta1))
    d["theta1"] = theta1
    d["theta2"] = theta1 if theta2 is None else theta2
    d["omega1"] = d["omega2"] = omega
    d["u1"] = d["u2"] = u
    d["clearance"] = clearance
    d["status"] = status
    d["solve_time"] = 1e-3
    return d


@pytest.fixture(scope="module")
def sc():
    return SCENARIOS[DEFAULT]


# -------------------------------------------------------------------------------- checks, hand-made


def test_checks_flag_a_converged_trajectory_and_when(sc):
    # from the top, reaching the goal 3 pi/2 (= -pi/2 mod 2 pi) at t = 2.0 s and staying
    theta = np.concatenate([np.linspace(math.pi / 2, GOAL, 21), np.full(80, GOAL)])
    theta[20:] += 0.01  # inside the 0.05 ball, not on the target
    chk = cosim.checks(trajectory(theta), sc)
    assert chk["converged"] is True
    assert chk["convergence_time"] == pytest.approx(2.0)
    assert chk["final_error"] == pytest.approx(math.sqrt(2) * 0.01)
    assert chk["min_clearance"] == pytest.approx(0.3) and chk["negative_clearance"] == []


def test_checks_wrap_angles_relative_to_the_target(sc):
    for k in (-1, 0, 1, 3):
        chk = cosim.checks(trajectory(np.full(30, TARGET + 2 * math.pi * k)), sc)
        assert chk["converged"] and chk["convergence_time"] == 0.0 and chk["final_error"] < 1e-12, k


def test_checks_flag_a_trajectory_that_never_settles(sc):
    t = 0.1 * np.arange(301)
    chk = cosim.checks(trajectory(GOAL + 0.3 * np.sin(2 * t)), sc)
    assert chk["converged"] is False and chk["convergence_time"] is None


def test_checks_need_the_ball_held_to_the_end_for_a_second(sc):
    theta = np.full(100, math.pi / 2)
    theta[-5:] = GOAL  # inside only for the last 0.4 s
    assert cosim.checks(trajectory(theta), sc)["converged"] is False
    theta = np.full(100, GOAL)
    theta[50] = math.pi / 2  # left the ball once, in the middle
    chk = cosim.checks(trajectory(theta), sc)
    assert chk["converged"] and chk["convergence_time"] == pytest.approx(5.1)


def test_checks_settled_needs_rest_anywhere_for_the_last_second(sc):
    theta = np.concatenate([np.linspace(math.pi / 2, 2.0, 5), np.full(11, 2.0)])  # at rest from 0.4 s
    chk = cosim.checks(trajectory(theta), sc)
    assert chk["settled"] is True and chk["converged"] is False  # at rest, not at the target
    assert cosim.checks(trajectory(theta[:-2]), sc)["settled"] is False  # at rest for 0.9 s only
    assert cosim.checks(trajectory(theta, omega=0.04), sc)["settled"] is False  # still moving
    assert cosim.checks(trajectory(np.full(20, GOAL)), sc)["settled"] is True
    assert cosim.mismatches(chk, dict(sc, expect={"settled": True, "converged": False})) == []


def test_checks_speed_counts_in_the_error(sc):
    chk = cosim.checks(trajectory(np.full(50, GOAL), omega=0.04), sc)  # |e| = 0.04 sqrt 2 > 0.05
    assert chk["converged"] is False


def test_checks_flag_every_negative_clearance_step(sc):
    clearance = np.full(50, 0.2)
    clearance[[10, 11, 30]] = [-0.01, -0.2, -1e-6]
    chk = cosim.checks(trajectory(np.full(50, GOAL), clearance=clearance), sc)
    assert chk["min_clearance"] == pytest.approx(-0.2)
    assert [t for t, _ in chk["negative_clearance"]] == pytest.approx([1.0, 1.1, 3.0])
    assert "clearance_nonnegative = True expected, got False" in cosim.mismatches(chk, sc)


def test_checks_limits_cost_and_status_counts(sc):
    d = trajectory(np.full(4, GOAL + 0.1), omega=[0.0, 6.0, 0.0, 0.0], u=[1.0, 2.0, 11.0, 99.0],
                   status=[2, 0, 3, 1])
    chk = cosim.checks(d, sc)
    # the last row's command is never applied
    assert chk["max_abs_u"] == [11.0, 11.0] and chk["u_within_limits"] is False
    assert chk["max_abs_omega"] == [6.0, 6.0] and chk["omega_within_limits"] is False
    q, r = 15.0, (2.0, 1.0)
    e2 = 2 * 0.1**2  # theta1 and theta2 both 0.1 off
    expected = sum(q * e2 + sum(rr * uu**2 for rr in r) for uu in (1.0, 2.0, 11.0))
    expected += 3 * 0.0  # omega weights q2 = q4 = 0
    assert chk["cost"] == pytest.approx(expected)
    assert (chk["infeasible_steps"], chk["fallback_steps"], chk["inexact_steps"]) == (1, 1, 1)
    assert chk["infeasible_at_start"] is True and chk["first_feasible_time"] == pytest.approx(0.1)


def test_mismatches_compare_each_expectation(sc):
    theta = np.concatenate([np.full(150, math.pi / 2), np.full(151, GOAL)])
    chk = cosim.checks(trajectory(theta), sc)
    assert chk["convergence_time"] == pytest.approx(15.0)
    assert cosim.mismatches(chk, sc) == []
    late = dict(sc, expect=dict(sc["expect"], max_convergence_time=10.0))
    assert cosim.mismatches(chk, late) == ["convergence by 10.0 s expected, got 15.0"]
    near = dict(sc, expect={"max_final_error": 0.1})
    assert cosim.mismatches(cosim.checks(trajectory(np.full(20, GOAL + 0.05)), sc), near) == []
    far = cosim.checks(trajectory(np.full(20, GOAL + 0.5)), sc)
    assert cosim.mismatches(far, near) == ["final error below 0.1 expected, got 0.707"]
    with pytest.raises(KeyError, match="unknown expectation"):
        cosim.mismatches(chk, dict(sc, expect={"teleported": True}))


# ------------------------------------------------------------------------- master sequences, FMUs


def test_gauss_seidel_first_step_reproduces_the_init_time_solve():
    res = cosim.simulate(DEFAULT, stop_time=0.5)
    assert [res["u1"][0], res["u2"][0]] == [res.init_outputs["u1"], res.init_outputs["u2"]]
    assert res.data["time"] == pytest.approx(0.1 * np.arange(6))
    assert res.data[0]["theta1"] == pytest.approx(math.pi / 2)


def test_jacobi_applies_the_init_time_command_first_and_each_solve_one_step_late():
    jac = cosim.simulate(DEFAULT, stop_time=1.0, ordering="jacobi")
    assert jac.delay_compensation is True
    assert [jac["u1"][0], jac["u2"][0]] == [jac.init_outputs["u1"], jac.init_outputs["u2"]]
    # without compensation the solve from x(t_k) equals the Gauss-Seidel solve from the same state
    late = cosim.simulate(DEFAULT, stop_time=1.0, ordering="jacobi", delay_compensation=False)
    gs = cosim.simulate(DEFAULT, stop_time=1.0)
    assert late["u1"][1] == pytest.approx(gs["u1"][0], abs=1e-6)
    assert late["u1"][1] != pytest.approx(jac["u1"][1], abs=1e-6)


#: Known: in A N=30 Q15 the delay-compensated plan starts from a prediction that differs from the
#: Gauss-Seidel measurement by ~1e-6, and at t = 1.3 s the SQP of this N = 30 OCP lands on another
#: local solution (omega2 differs by 0.68 rad/s); both runs converge to the same end state. Kept as a
#: strict xfail until the NMPC's local-solution sensitivity is fixed (issue 3).
DIVERGING_LOCAL_SOLUTION = {"A_N30_Q15"}


@pytest.mark.parametrize(
    "name",
    [
        pytest.param(
            n,
            marks=pytest.mark.xfail(strict=True, reason="A N=30: another local SQP solution at t = 1.3 s"),
        )
        if n in DIVERGING_LOCAL_SOLUTION
        else n
        for n in CONVERGING
    ],
)
def test_jacobi_with_delay_compensation_matches_gauss_seidel(name):
    gs = cosim.simulate(name)
    jac = cosim.simulate(name, ordering="jacobi")
    sc = cosim.get_scenario(name)
    if sc["controller"]["approach"] == 2 or name.startswith("task_"):
        # Minimum time plans from the one-step prediction pick other horizons, and the task suite's
        # steps that stop at the iteration limit, wait for a moving obstacle or turn to a new target
        # pick another branch from a 1e-6 difference, so the swings part; what must hold is the
        # outcome: converged to the target and clear of every obstacle.
        for res in (gs, jac):
            chk = cosim.checks(res)
            assert chk["converged"] and chk["min_clearance"] >= 0.0, (name, chk["converged"], chk["min_clearance"])
        return
    diff = np.abs(gs.state() - jac.state())
    worst = np.unravel_index(np.argmax(diff), diff.shape)
    assert diff.max() < 0.05, (
        f"{name}: max |x_gs - x_jacobi| = {diff.max():.4f} ({cosim.STATE[worst[1]]} at t = {gs['time'][worst[0]]:.1f} s)"
    )
    assert cosim.checks(jac)["converged"] == cosim.checks(gs)["converged"]


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="ordering"):
        cosim.simulate(DEFAULT, ordering="random")
    with pytest.raises(ValueError, match="multiple of dt"):
        cosim.simulate(DEFAULT, stop_time=0.25)
    with pytest.raises(ValueError, match="zero_start"):
        cosim.simulate(DEFAULT, zero_start=True)
    with pytest.raises(KeyError, match="no scenario"):
        cosim.get_scenario("A_N99")


# --------------------------------------------------------------------------------- report and plots


def test_cli_prints_the_table_and_writes_csv_and_markdown(tmp_path, capsys):
    rc = cosim.main(["--stop-time", "1.0", "--no-plot", "--csv", str(tmp_path / "run.csv"),
                     "--markdown", str(tmp_path / "table.md")])
    out = capsys.readouterr().out
    assert rc == 0 and DEFAULT in out and "expectations not checked" in out
    rows = np.genfromtxt(tmp_path / "run.csv", delimiter=",", names=True)
    assert len(rows) == 11 and rows["theta1"][0] == pytest.approx(math.pi / 2)
    md = (tmp_path / "table.md").read_text()
    assert f"| {DEFAULT} |" in md and SCENARIOS[DEFAULT]["paper_claim"] in md


def test_plots_and_animation_are_written(tmp_path):
    import plots

    res = cosim.simulate(DEFAULT, stop_time=2.0)
    paths = plots.plot_run(res, tmp_path) + [plots.animate(res, tmp_path / "arm.gif")]
    for p in paths:
        assert p.exists() and p.stat().st_size > 10_000, p
    assert paths[-1].read_bytes()[:6] == b"GIF89a"
