//! `cosim`: run closed-loop scenarios of scripts/scenarios.toml or a user's scenario file through the
//! packaged FMUs with the Rust host, with the `--set` overrides of scripts/cosim.py, print the same
//! check table and optionally write the same CSV.
//! Exit status: 0 when every outcome matches its expectation, 1 on a mismatch, 2 on an error.
#![forbid(unsafe_code)]

use std::path::PathBuf;
use std::process::ExitCode;

use fmi2_host::cosim::{self, Options, Ordering};
use fmi2_host::scenario::{MODELS, Models, STATE, Scenario, ScenarioFile, parse_set};
use fmi2_host::{FmiError, Fmu, InstanceOptions, LogLine, Status, Value};

const USAGE: &str = "usage: cosim [--scenario NAME]... [--all] [--list] [--scenarios FILE]
             [--set NAME=VALUE]... [--stop-time S] [--ordering gauss-seidel|jacobi]
             [--csv PATH] [--fmu-dir DIR] [--echo-log]

  --scenario NAME   scenario to run (repeatable; default: the file's default scenario)
  --all             run every scenario
  --list            list the scenarios and exit
  --stop-time S     stop time [s] (default: the scenario's; expectations are then not checked)
  --ordering O      gauss-seidel (default) or jacobi
  --csv PATH        write the trajectory (a directory when several scenarios run)
  --fmu-dir DIR     where arm_nmpc.fmu and two_link_arm.fmu are (default: <repo>/target/fmu)
  --scenarios FILE  scenario file (default: <repo>/scripts/scenarios.toml); its scenarios start
                    from the built-in [common], then the file's [common]; only the parameters
                    that differ need writing, every other key is optional
  --set NAME=VALUE  a parameter or input start value of either FMU (repeatable): NAME is
                    arm_nmpc.VAR or two_link_arm.VAR (controller.VAR, plant.VAR), or a bare VAR
                    for every FMU that has it; it wins over what the harness derives from the
                    scenario, and the checks use it (as scripts/cosim.py --help explains)
  --echo-log        print every FMU log line to stderr as it arrives";

#[derive(Debug)]
struct Args {
    scenarios: Vec<String>,
    all: bool,
    list: bool,
    stop_time: Option<f64>,
    ordering: Ordering,
    csv: Option<PathBuf>,
    fmu_dir: PathBuf,
    scenario_file: PathBuf,
    set: Vec<String>,
    echo_log: bool,
}

fn repo_root() -> PathBuf {
    PathBuf::from(env!("ARM_NMPC_ROOT"))
}

fn parse_args(mut it: impl Iterator<Item = String>) -> Result<Args, String> {
    let root = repo_root();
    let mut args = Args {
        scenarios: Vec::new(),
        all: false,
        list: false,
        stop_time: None,
        ordering: Ordering::GaussSeidel,
        csv: None,
        fmu_dir: root.join("target/fmu"),
        scenario_file: root.join("scripts/scenarios.toml"),
        set: Vec::new(),
        echo_log: false,
    };
    while let Some(arg) = it.next() {
        let mut value = |name: &str| it.next().ok_or_else(|| format!("{name} needs a value"));
        match arg.as_str() {
            "--scenario" => args.scenarios.push(value("--scenario")?),
            "--all" => args.all = true,
            "--list" => args.list = true,
            "--stop-time" => {
                let v = value("--stop-time")?;
                let s: f64 = v
                    .parse()
                    .map_err(|_| format!("--stop-time must be a number, was {v:?}"))?;
                args.stop_time = Some(s);
            }
            "--ordering" => args.ordering = Ordering::parse(&value("--ordering")?)?,
            "--csv" => args.csv = Some(value("--csv")?.into()),
            "--fmu-dir" => args.fmu_dir = value("--fmu-dir")?.into(),
            "--scenarios" => args.scenario_file = value("--scenarios")?.into(),
            "--set" => args.set.push(value("--set")?),
            "--echo-log" => args.echo_log = true,
            "-h" | "--help" => return Err(String::new()),
            other => return Err(format!("unknown argument {other:?}")),
        }
    }
    Ok(args)
}

fn run(args: &Args) -> Result<bool, String> {
    let file = ScenarioFile::read(&args.scenario_file)?;
    if args.list {
        for sc in &file.scenarios {
            let default = if sc.name == file.default {
                "  (default)"
            } else {
                ""
            };
            println!("{:<22} {}{default}", sc.name, sc.title);
        }
        return Ok(true);
    }
    let names: Vec<String> = if args.all {
        file.scenarios.iter().map(|s| s.name.clone()).collect()
    } else if args.scenarios.is_empty() {
        vec![file.default.clone()]
    } else {
        args.scenarios.clone()
    };
    let scenarios = names
        .iter()
        .map(|n| file.get(Some(n)))
        .collect::<Result<Vec<_>, _>>()?;
    let open = |id: &str| {
        let path = args.fmu_dir.join(format!("{id}.fmu"));
        Fmu::open(&path).map_err(|e| {
            format!(
                "{e}\n(build the FMUs with `source scripts/venv.sh && $PY scripts/build_fmus.py`)"
            )
        })
    };
    let controller = open("arm_nmpc")?;
    let plant = open("two_link_arm")?;
    let models = Models {
        controller: controller.description(),
        plant: plant.description(),
    };
    let extra = parse_set(&models, &args.set)?;
    let scenarios = scenarios
        .iter()
        .map(|sc| sc.prepare(&extra, &models))
        .collect::<Result<Vec<_>, _>>()?;
    let delay_compensation = |sc: &Scenario| {
        sc.delay_compensation_set()
            .unwrap_or(args.ordering == Ordering::Jacobi)
    };
    for sc in &scenarios {
        let stop_time = args.stop_time.unwrap_or(sc.stop_time);
        if cosim::steps(stop_time, sc.dt).is_none() {
            return Err(format!(
                "stop time {} s is not a positive multiple of dt = {} s (scenario {:?})",
                cosim::format_g(stop_time, 6),
                cosim::format_g(sc.dt, 6),
                sc.name
            ));
        }
        preflight(&controller, &plant, sc, delay_compensation(sc))?;
    }
    let mut rows = Vec::new();
    let mut written = Vec::new();
    for sc in &scenarios {
        let options = Options {
            stop_time: args.stop_time,
            ordering: args.ordering,
            delay_compensation: Some(delay_compensation(sc)),
            echo_log: args.echo_log,
            ..Options::default()
        };
        let run = cosim::simulate(&controller, &plant, sc, &options).map_err(|e| e.to_string())?;
        let chk = cosim::checks(&run, sc)?;
        let bad = if args.stop_time.is_none() {
            cosim::mismatches(&chk, sc)?
        } else {
            Vec::new()
        };
        if let Some(csv) = &args.csv {
            let path = if scenarios.len() > 1 {
                csv.join(format!("{}.csv", sc.name))
            } else {
                csv.clone()
            };
            cosim::write_csv(&run, &path)
                .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
            written.push((sc.name.clone(), path));
        }
        for (t, line) in &run.log {
            eprintln!(
                "  {} t={t:5.1} [{}] {}: {}",
                sc.name,
                line.status.name().to_uppercase(),
                line.category,
                line.message
            );
        }
        eprintln!(
            "{}: {} rows, wall time {:.6} s (fmi2_host, {})",
            sc.name,
            run.rows.len(),
            run.wall_time,
            run.ordering.name()
        );
        rows.push((sc.name.clone(), chk, bad));
    }
    println!("{}", cosim::table(&rows));
    for sc in &scenarios {
        if !sc.set.is_empty() {
            println!("{}: with {}", sc.name, sc.describe_set());
        }
    }
    for (name, path) in &written {
        println!("{name}: {}", path.display());
    }
    if args.stop_time.is_some() {
        println!("(--stop-time given: expectations not checked)");
    }
    Ok(rows.iter().all(|(_, _, bad)| bad.is_empty()))
}

/// The FMU's last error line (else its last warning): the cause it gives for refusing.
fn last_error(error: &FmiError, log: &[LogLine]) -> String {
    let lines: Vec<&LogLine> = error.log().iter().chain(log).collect();
    for kinds in [
        &[Status::Error, Status::Fatal][..],
        &[Status::Discard, Status::Warning][..],
    ] {
        if let Some(line) = lines.iter().rev().find(|l| kinds.contains(&l.status)) {
            return line.message.clone();
        }
    }
    error
        .to_string()
        .lines()
        .next()
        .unwrap_or_default()
        .to_owned()
}

/// Give each FMU the scenario's parameters, then its `set` values one by one, and initialise it:
/// a value an FMU refuses is an error line that names it and quotes the FMU's log.
fn preflight(
    controller: &Fmu,
    plant: &Fmu,
    sc: &Scenario,
    delay_compensation: bool,
) -> Result<(), String> {
    for (model, instance) in MODELS {
        let (fmu, mut base) = if model == MODELS[0].0 {
            let mut p = sc.controller_parameters(delay_compensation);
            p.extend(
                STATE
                    .iter()
                    .zip(sc.x0)
                    .map(|(n, v)| ((*n).to_owned(), Value::Real(v))),
            );
            (controller, p)
        } else {
            (plant, sc.plant_parameters())
        };
        let own = base.len();
        base.extend(sc.overrides(model));
        let options = InstanceOptions {
            logging_on: true,
            ..InstanceOptions::default()
        };
        let mut inst = fmu
            .instantiate(&format!("check_{instance}"), options)
            .map_err(|e| e.to_string())?;
        inst.setup_experiment(None, 0.0, None)
            .map_err(|e| e.to_string())?;
        for (i, (name, value)) in base.iter().enumerate() {
            if let Err(e) = inst.set(name, value.clone()) {
                let source = if i < own { "from the scenario" } else { "set" };
                return Err(format!(
                    "{model}.{name}={value} ({source}) refused by the FMU: {}",
                    last_error(&e, &inst.log())
                ));
            }
        }
        let init = inst
            .enter_initialization_mode()
            .and_then(|()| inst.exit_initialization_mode());
        if let Err(e) = init {
            return Err(format!(
                "{model} refused the parameters of scenario {:?} at initialisation: {}",
                sc.name,
                last_error(&e, &inst.log())
            ));
        }
        let _ = inst.terminate();
    }
    Ok(())
}

fn main() -> ExitCode {
    let args = match parse_args(std::env::args().skip(1)) {
        Ok(a) => a,
        Err(e) => {
            if e.is_empty() {
                println!("{USAGE}");
                return ExitCode::SUCCESS;
            }
            eprintln!("cosim: {e}\n{USAGE}");
            return ExitCode::from(2);
        }
    };
    match run(&args) {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(1),
        Err(e) => {
            eprintln!("cosim: {e}");
            ExitCode::from(2)
        }
    }
}
