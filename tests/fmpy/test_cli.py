"""The command line of scripts/cosim.py on the real FMUs: user scenario files that give only their
parameters, ``--set`` overrides that reach the FMUs and the checks, user errors as one line with exit
status 2, progress without a terminal, the GIF only on request, and scripts/venv.sh leaving the
caller's shell options alone."""

import math
import subprocess
import sys

import cosim
import numpy as np
import pytest
from fmu_tools import ROOT, Slave

DOWN = -math.pi / 2
UP = math.pi / 2


def write(tmp_path, text, name="user.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def run_cli(*argv):
    """scripts/cosim.py as a user runs it: (exit status, stdout, stderr)."""
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "cosim.py"), *argv], cwd=ROOT,
                          capture_output=True, text=True)
    return proc.returncode, proc.stdout, proc.stderr


# ---------------------------------------------------------------------------------- scenario files


def test_a_user_file_needs_only_its_parameters(tmp_path):
    path = write(tmp_path, "[scenario.mine]\ncontroller = { horizon = 25 }\n")
    scenarios, default = cosim.load_scenarios(path)
    builtin, _ = cosim.load_scenarios()
    sc = scenarios["mine"]
    assert default == "mine" and sc["title"] == "mine" and sc["paper_claim"] == sc["note"] == ""
    assert sc["controller"]["horizon"] == 25
    common = builtin["A_N20"]  # the paper's setup, i.e. the built-in [common] with horizon 20
    for key in ("stop_time", "x0", "target", "obstacles", "arm"):
        assert sc[key] == common[key], key
    assert {k: v for k, v in sc["controller"].items() if k != "horizon"} == {
        k: v for k, v in common["controller"].items() if k != "horizon"}
    assert sc["expect"] == {"u_within_limits": True}  # the built-in [common.expect]


def test_a_file_common_table_merges_key_by_key_over_the_builtin_one(tmp_path):
    path = write(tmp_path, "[common]\nstop_time = 2.0\ncontroller = { q1 = 15.0 }\n"
                           "[scenario.a]\n[scenario.b]\ncontroller = { q3 = 15.0 }\nstop_time = 3.0\n")
    scenarios, _ = cosim.load_scenarios(path)
    assert scenarios["a"]["stop_time"] == 2.0 and scenarios["b"]["stop_time"] == 3.0
    assert scenarios["a"]["controller"]["q1"] == scenarios["b"]["controller"]["q1"] == 15.0
    assert scenarios["b"]["controller"]["q3"] == 15.0 and scenarios["a"]["controller"]["q3"] == 1.0
    assert scenarios["a"]["controller"]["u1_max"] == 10.0


def test_a_user_scenario_runs_and_its_checks_are_right(tmp_path):
    # at rest on the target: converged from t = 0; from the top: not converged within 2 s
    path = write(tmp_path, f"""
[common]
stop_time = 2.0
controller = {{ q1 = 15.0, q3 = 15.0 }}

[scenario.resting]
x0 = [{DOWN!r}, 0.0, {DOWN!r}, 0.0]
expect = {{ converged = true, max_convergence_time = 0.0, clearance_nonnegative = true }}

[scenario.hopeful]
expect = {{ converged = true }}
""")
    rc, out, err = run_cli("--scenarios", str(path), "--all", "--no-plot", "--csv", str(tmp_path / "csv"))
    assert rc == 1, err  # the hopeful one is a mismatch
    rows = {line.split()[0]: line for line in out.splitlines() if line.startswith(("resting", "hopeful"))}
    assert "yes @ 0.0 s" in rows["resting"] and rows["resting"].rstrip().endswith("ok")
    assert "MISMATCH" in rows["hopeful"]
    assert "hopeful: converged = True expected, got False" in out
    data = np.genfromtxt(tmp_path / "csv" / "resting.csv", delimiter=",", names=True)
    assert len(data) == 21 and np.allclose(data["theta1"], DOWN, atol=1e-9)
    # the same parameters as the built-in Fig. 7 scenario give the same run, bit for bit
    hopeful = cosim.prepare(cosim.get_scenario("hopeful", path))
    mine = cosim.simulate(hopeful)
    ref = cosim.simulate("A_N20_Q15", stop_time=2.0)
    for n in cosim.STATE + ("u1", "u2"):
        assert np.array_equal(mine[n], ref[n]), n


# ---------------------------------------------------------------------------------------- --set


def test_set_values_are_typed_by_the_model_description():
    sets = cosim.parse_set(["arm_nmpc.horizon=25", "plant.M2=1.2", "controller.state_constraints=false",
                            "damping1=0.1", "obstacle_r=0.3"])
    sc = cosim.prepare("A_N20_Q15", sets)
    assert sc["set"]["arm_nmpc"]["horizon"] == 25 and isinstance(sc["set"]["arm_nmpc"]["horizon"], int)
    assert sc["set"]["arm_nmpc"]["state_constraints"] is False
    assert sc["set"]["two_link_arm"] == {"M2": 1.2, "damping1": 0.1, "obstacle_r": 0.3}
    assert sc["set"]["arm_nmpc"]["obstacle_r"] == 0.3  # a bare name: every FMU that has it
    # the checks read the controller table: the values set are there
    assert sc["controller"]["horizon"] == 25 and sc["controller"]["state_constraints"] is False
    assert "M2" not in sc["controller"]  # the plant's mass is not the controller's model
    assert cosim.obstacles_seen(sc, "two_link_arm") == [(0.75, 0.0, 0.3)]


def test_set_reaches_the_fmus():
    sc = cosim.prepare("A_N20_Q15", cosim.parse_set(["two_link_arm.M2=1.2", "two_link_arm.theta1_0=1.0",
                                                      "arm_nmpc.horizon=25"]))
    res = cosim.simulate(sc, stop_time=0.5)
    ref = cosim.simulate("A_N20_Q15", stop_time=0.5)
    assert res["theta1"][0] == 1.0 and ref["theta1"][0] == UP  # the plant starts where it was told
    assert sc["x0"][0] == 1.0  # and the scenario says so
    # E = M1 g y_elbow + M2 g y_tip: the start's energy tells the plant's tip mass
    moved = Slave("two_link_arm")
    try:
        moved.initialize(**cosim.applied_parameters(sc, "two_link_arm"))
        assert moved.get("M2") == 1.2
    finally:
        moved.close()
    y_tip = math.sin(1.0) + math.sin(UP)
    assert res["energy"][0] == pytest.approx(9.81 * (math.sin(1.0) + 1.2 * y_tip), rel=1e-12)
    ctrl = Slave("arm_nmpc")
    try:
        ctrl.initialize(**cosim.applied_parameters(sc, "arm_nmpc"), **dict(zip(cosim.STATE, sc["x0"])))
        assert ctrl.get("horizon") == 25
    finally:
        ctrl.close()


def test_set_of_the_target_limits_and_delay_compensation_changes_the_checks():
    sets = cosim.parse_set(["two_link_arm.theta1_0=-1.5707963267948966", "two_link_arm.theta2_0=-1.5707963267948966",
                            "arm_nmpc.target_theta1=3.141592653589793", "arm_nmpc.u1_max=4", "arm_nmpc.delay_compensation=true"])
    sc = cosim.prepare("A_N20_Q15", sets)
    assert sc["target"] == [math.pi, DOWN] and sc["controller"]["u1_max"] == 4.0
    assert cosim.delay_compensation_for(sc, "gauss-seidel") is True
    assert cosim.main(["--scenario", "A_N20_Q15", "--stop-time", "1.0", "--no-plot", "--no-progress",
                       "--set", "arm_nmpc.delay_compensation=true"]) == 0
    res = cosim.simulate(sc, stop_time=1.0, delay_compensation=True)
    chk = cosim.checks(res, sc)
    # the error is measured to the target set (theta1 = pi), not to the scenario's (-pi/2) the arm starts at
    e = np.hypot.reduce([cosim.wrap(res["theta1"][-1] - math.pi), res["omega1"][-1],
                         cosim.wrap(res["theta2"][-1] - DOWN), res["omega2"][-1]])
    assert chk["final_error"] == pytest.approx(e, rel=1e-12) and chk["final_error"] > 0.5
    assert chk["u_max"][0] == 4.0 and chk["max_abs_u"][0] <= 4.0 + 1e-9 and chk["u_within_limits"]


def test_a_file_set_table_and_the_command_line_combine(tmp_path):
    path = write(tmp_path, "[scenario.a]\nstop_time = 1.0\nset = { plant = { M2 = 1.5 }, arm_nmpc = { horizon = 15 } }\n")
    sc = cosim.prepare(cosim.get_scenario("a", path), cosim.parse_set(["two_link_arm.M2=1.2"]))
    assert sc["set"] == {"two_link_arm": {"M2": 1.2}, "arm_nmpc": {"horizon": 15}}
    rc, out, err = run_cli("--scenarios", str(path), "--no-plot", "--set", "two_link_arm.M2=1.2")
    assert rc == 0, err
    assert "a: with two_link_arm.M2=1.2 arm_nmpc.horizon=15" in out


# ----------------------------------------------------------------------------------- user errors


BAD_FILE = "[scenario.a]\ncontoller = { horizon = 25 }\n"


@pytest.mark.parametrize("argv, message", [
    (["--stop-time", "0.25"], "stop time 0.25 s is not a positive multiple of dt = 0.1 s (scenario 'A_N20_Q15')"),
    (["--stop-time", "-1"], "is not a positive multiple of dt"),
    (["--stop-time", "soon"], "argument --stop-time: invalid float value: 'soon'"),
    (["--scenario", "A_N20_Q16"], "no scenario 'A_N20_Q16' (did you mean A_N20_Q15"),
    (["--set", "arm_nmpc.horizn=25"], "arm_nmpc has no variable 'horizn' (did you mean horizon, horizon_used?)"),
    (["--set", "two_link_arm.m2=1.2"], "two_link_arm has no variable 'm2' (did you mean M2"),
    (["--set", "robot.M2=1.2"], "unknown model 'robot' in 'robot.M2'"),
    (["--set", "horizont=25"], "no FMU has a variable 'horizont' (did you mean arm_nmpc.horizon"),
    (["--set", "horizon"], "--set 'horizon': expected NAME=VALUE"),
    (["--set", "arm_nmpc.horizon=2.5"], "arm_nmpc.horizon is an Integer, was '2.5'"),
    (["--set", "arm_nmpc.q1=heavy"], "arm_nmpc.q1 is a Real, was 'heavy'"),
    (["--set", "arm_nmpc.state_constraints=maybe"], "arm_nmpc.state_constraints is a Boolean (true/false), was 'maybe'"),
    (["--set", "arm_nmpc.u1=1"], "arm_nmpc.u1 is an output; only parameters and inputs can be set"),
    (["--set", "arm_nmpc.q1=nan"], "arm_nmpc.q1=nan (from the scenario) refused by the FMU: fmi2SetReal: vr 101: q1 must not be NaN"),
    (["--set", "arm_nmpc.horizon=0"], "arm_nmpc refused the parameters of scenario 'A_N20_Q15' at initialisation: "
                                      "fmi2ExitInitializationMode: horizon must be >= 1, was 0"),
    (["--set", "two_link_arm.damping1=nan"], "two_link_arm.damping1=nan (set) refused by the FMU"),
    (["--scenarios", "missing.toml"], "cannot read missing.toml: No such file or directory"),
    (["--stop-time", "0.2", "--no-progress", "--csv", "{tmp}/typo.toml/run.csv"], "cannot write {tmp}/typo.toml"),
    (["--scenarios", "{tmp}/broken.toml"], "broken.toml: not valid TOML: "),
    (["--scenarios", "{tmp}/typo.toml"], "typo.toml: scenario 'a': unknown key 'contoller' (did you mean controller?)"),
])
def test_user_errors_are_one_line_and_exit_2(tmp_path, argv, message):
    write(tmp_path, "[scenario.a\n", "broken.toml")
    write(tmp_path, BAD_FILE, "typo.toml")
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    message = message.replace("{tmp}", str(tmp_path))
    rc, out, err = run_cli(*argv, "--no-plot")
    assert rc == 2, (out, err)
    lines = err.splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("cosim.py: error: ") and message in lines[0], lines[0]


# ------------------------------------------------------------------------------- progress and plots


def test_progress_without_a_terminal_is_log_lines(capsys):
    assert cosim.main(["--stop-time", "1.0", "--no-plot"]) == 0
    err = capsys.readouterr().err
    assert "\r" not in err
    lines = [ln for ln in err.splitlines() if ln.startswith("A_N20_Q15: ")]
    assert [ln.split()[1] for ln in lines] == [f"{p}%" for p in range(10, 101, 10)]
    assert "(10/10 steps" in lines[-1]


def test_plots_by_default_and_the_gif_only_when_asked(tmp_path, monkeypatch):
    monkeypatch.setattr(cosim, "RESULTS", tmp_path)
    assert cosim.main(["--stop-time", "1.0", "--no-progress"]) == 0
    out = tmp_path / "A_N20_Q15"
    assert (out / "trajectory.png").stat().st_size > 10_000 and (out / "solver.png").stat().st_size > 10_000
    assert not (out / "arm.gif").exists()
    assert cosim.main(["--stop-time", "1.0", "--no-progress", "--no-plot", "--gif"]) == 0
    assert (out / "arm.gif").read_bytes()[:6] == b"GIF89a"


# ---------------------------------------------------------------------------------------- venv.sh


def test_sourcing_venv_sh_keeps_the_callers_shell_options():
    script = (
        'set +e; before="$-|$(set +o)|$(shopt -p)"; source scripts/venv.sh || exit 9; '
        'after="$-|$(set +o)|$(shopt -p)"; false; [ "$before" = "$after" ] || { echo changed; exit 3; }; '
        '"$PY" -c "import fmpy" && echo alive'
    )
    proc = subprocess.run(["bash", "-c", script], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stdout.strip().endswith("alive"), proc.stdout + proc.stderr
    # a caller with its own options (scripts/run, scripts/test) keeps them too
    strict = 'set -euo pipefail; before="$-"; source scripts/venv.sh; [ "$-" = "$before" ] && echo kept'
    proc = subprocess.run(["bash", "-c", strict], cwd=ROOT, capture_output=True, text=True)
    assert proc.stdout.strip().endswith("kept"), proc.stdout + proc.stderr
