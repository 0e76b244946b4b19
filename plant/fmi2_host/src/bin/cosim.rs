//! `cosim`: run closed-loop scenarios of scripts/scenarios.toml through the packaged FMUs with the
//! Rust host, print the same check table as scripts/cosim.py and optionally write the same CSV.
//! Exit status: 0 when every outcome matches its expectation, 1 on a mismatch, 2 on an error.
#![forbid(unsafe_code)]

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use fmi2_host::Fmu;
use fmi2_host::cosim::{self, Options, Ordering};
use fmi2_host::scenario::ScenarioFile;

const USAGE: &str = "usage: cosim [--scenario NAME]... [--all] [--list] [--stop-time S]
             [--ordering gauss-seidel|jacobi] [--csv PATH] [--fmu-dir DIR] [--scenarios FILE]
             [--echo-log]

  --scenario NAME   scenario to run (repeatable; default: the file's default scenario)
  --all             run every scenario
  --list            list the scenarios and exit
  --stop-time S     stop time [s] (default: the scenario's; expectations are then not checked)
  --ordering O      gauss-seidel (default) or jacobi
  --csv PATH        write the trajectory (a directory when several scenarios run)
  --fmu-dir DIR     where arm_nmpc.fmu and two_link_arm.fmu are (default: <repo>/target/fmu)
  --scenarios FILE  scenario file (default: <repo>/scripts/scenarios.toml)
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
    echo_log: bool,
}

fn repo_root() -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    root.canonicalize().unwrap_or(root)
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
    let options = Options {
        stop_time: args.stop_time,
        ordering: args.ordering,
        echo_log: args.echo_log,
        ..Options::default()
    };
    let mut rows = Vec::new();
    let mut written = Vec::new();
    for sc in &scenarios {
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
    for (name, path) in &written {
        println!("{name}: {}", path.display());
    }
    if args.stop_time.is_some() {
        println!("(--stop-time given: expectations not checked)");
    }
    Ok(rows.iter().all(|(_, _, bad)| bad.is_empty()))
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
