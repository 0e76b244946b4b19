//! The closed-loop scenarios of a scenario file (scripts/scenarios.toml or a user's), read the way
//! scripts/cosim.py reads them: the built-in `[common]` of scripts/scenarios.toml, then the file's
//! own `[common]` (optional), then each `[scenario.NAME]`, merged table by table (nested tables key
//! by key); every key but the parameters is optional. Parameter overrides (a scenario's `set` table,
//! `--set NAME=VALUE`) are typed by the FMUs' model descriptions in [`Scenario::prepare`], and the
//! parameters of each FMU come out with the same names and order as in the Python harness.
#![forbid(unsafe_code)]

use std::path::Path;

use crate::description::{Causality, ModelDescription, Value, VarType, Variability};

/// The state names, in the order of `x0` and of the plant outputs.
pub const STATE: [&str; 4] = ["theta1", "omega1", "theta2", "omega2"];

/// scripts/scenarios.toml as built: its `[common]` is the default of every scenario file.
pub const BUILTIN: &str = include_str!(concat!(env!("ARM_NMPC_ROOT"), "/scripts/scenarios.toml"));

/// The model identifiers and the instance names the harness gives them (accepted as aliases).
pub const MODELS: [(&str, &str); 2] = [("arm_nmpc", "controller"), ("two_link_arm", "plant")];

const FILE_KEYS: [&str; 3] = ["default", "common", "scenario"];
const SCENARIO_KEYS: [&str; 14] = [
    "title",
    "figure",
    "paper_claim",
    "note",
    "stop_time",
    "x0",
    "target",
    "obstacles",
    "arm",
    "controller",
    "expect",
    "set",
    "motion",
    "targets",
];
const MOTION_KEYS: [&str; 3] = ["obstacle", "velocity", "waypoints"];
const EXPECTATIONS: [&str; 9] = [
    "converged",
    "max_convergence_time",
    "max_final_error",
    "infeasible_at_start",
    "clearance_nonnegative",
    "u_within_limits",
    "omega_within_limits",
    "target_reported",
    "settled",
];
/// Controller parameters the harness derives from scenario fields other than `controller`.
const DERIVED_BY_HARNESS: [&str; 3] = ["target_theta1", "target_theta2", "delay_compensation"];

/// One explicit parameter value for one FMU, applied after the scenario's own parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct Override {
    /// `arm_nmpc` or `two_link_arm`.
    pub model: String,
    pub name: String,
    /// Typed by the model description after [`Scenario::prepare`]; before, as written.
    pub value: Value,
}

/// One scenario, merged over `[common]`.
#[derive(Debug, Clone)]
pub struct Scenario {
    pub name: String,
    pub title: String,
    pub stop_time: f64,
    /// `[theta1, omega1, theta2, omega2]` in the scenario's convention.
    pub x0: [f64; 4],
    /// `[theta1, theta2]`.
    pub target: [f64; 2],
    /// `[x, y, r]` circles (their start positions).
    pub obstacles: Vec<[f64; 3]>,
    /// `motion`: the moving obstacles.
    pub motion: Vec<Motion>,
    /// `targets`: `[t, theta1, theta2]` target changes.
    pub targets: Vec<[f64; 3]>,
    /// `arm` table: L1, L2, M1, M2, g, convention (passed to both FMUs).
    pub arm: Vec<(String, Value)>,
    /// `controller` table: arm_nmpc parameter names as written.
    pub controller: Vec<(String, Value)>,
    /// `expect` table.
    pub expect: Vec<(String, Value)>,
    /// `set` table and `--set` values, in the order given.
    pub set: Vec<Override>,
    /// Controller communication step `controller.dt` \[s\].
    pub dt: f64,
}

/// One `motion` entry: obstacle `obstacle` (1-based) moves at `velocity`, or along `waypoints`
/// `[t, x, y]` and at `velocity` after the last.
#[derive(Debug, Clone, PartialEq)]
pub struct Motion {
    pub obstacle: usize,
    pub velocity: [f64; 2],
    pub waypoints: Vec<[f64; 3]>,
}

/// What the harness sets at one communication point: (model, variable, value) in order.
pub type Events = std::collections::BTreeMap<usize, Vec<(&'static str, String, f64)>>;

/// An array of `[a, b, c]` number triples (`what` names it in the error).
fn triples(v: Option<&toml::Value>, what: &str) -> Result<Vec<[f64; 3]>, String> {
    let Some(v) = v else {
        return Ok(Vec::new());
    };
    let arr = v
        .as_array()
        .ok_or_else(|| format!("{what} must be an array"))?;
    arr.iter()
        .map(|e| {
            let a = e.as_array().map(Vec::as_slice).unwrap_or_default();
            let c: Vec<f64> = a.iter().filter_map(number).collect();
            if c.len() != a.len() {
                return Err(format!("{what}: {e} is not 3 numbers"));
            }
            <[f64; 3]>::try_from(c.as_slice()).map_err(|_| format!("{what}: {e} is not 3 numbers"))
        })
        .collect()
}

/// Times strictly increasing and `> min` (or `>= 0` with `min` = None).
fn increasing(times: &[f64], positive: bool) -> bool {
    times.windows(2).all(|w| w[0] < w[1])
        && times
            .iter()
            .all(|&t| if positive { t > 0.0 } else { t >= 0.0 })
}

fn parse_motion(sc: &toml::Table, name: &str, count: usize) -> Result<Vec<Motion>, String> {
    let where_ = format!("scenario {name:?}: motion");
    let Some(list) = sc.get("motion") else {
        return Ok(Vec::new());
    };
    let list = list
        .as_array()
        .ok_or_else(|| format!("{where_} must be an array of tables"))?;
    let mut out: Vec<Motion> = Vec::new();
    for m in list {
        let t = m
            .as_table()
            .ok_or_else(|| format!("{where_} must be an array of tables"))?;
        known(t, &MOTION_KEYS, &where_)?;
        let i = t
            .get("obstacle")
            .and_then(toml::Value::as_integer)
            .and_then(|i| usize::try_from(i).ok())
            .filter(|i| (1..=count).contains(i) && !out.iter().any(|m| m.obstacle == *i))
            .ok_or_else(|| {
                format!("{where_}: obstacle must name one of obstacles 1..{count} once")
            })?;
        let velocity = match t.get("velocity") {
            None => [0.0; 2],
            Some(v) => {
                let c: Vec<f64> = v
                    .as_array()
                    .map(|a| a.iter().filter_map(number).collect())
                    .unwrap_or_default();
                <[f64; 2]>::try_from(c.as_slice())
                    .map_err(|_| format!("{where_} of obstacle {i}: velocity needs 2 numbers"))?
            }
        };
        let waypoints = triples(
            t.get("waypoints"),
            &format!("{where_} of obstacle {i}: waypoints"),
        )?;
        let times: Vec<f64> = waypoints.iter().map(|w| w[0]).collect();
        if !increasing(&times, true) {
            return Err(format!(
                "{where_} of obstacle {i}: waypoint times must be > 0 and increasing"
            ));
        }
        out.push(Motion {
            obstacle: i,
            velocity,
            waypoints,
        });
    }
    Ok(out)
}

/// A scenario file: its scenarios in file order and the default name.
#[derive(Debug, Clone)]
pub struct ScenarioFile {
    pub scenarios: Vec<Scenario>,
    pub default: String,
}

/// The model descriptions of the two FMUs, for names and types.
#[derive(Debug, Clone, Copy)]
pub struct Models<'a> {
    pub controller: &'a ModelDescription,
    pub plant: &'a ModelDescription,
}

impl<'a> Models<'a> {
    /// The description of `arm_nmpc` or `two_link_arm`.
    pub fn of(&self, model: &str) -> &'a ModelDescription {
        if model == MODELS[0].0 {
            self.controller
        } else {
            self.plant
        }
    }

    fn has(&self, model: &str, name: &str) -> bool {
        self.of(model).variable(name).is_ok()
    }

    fn names(&self, model: &str) -> Vec<&'a str> {
        self.of(model)
            .variables
            .iter()
            .map(|v| v.name.as_str())
            .collect()
    }
}

/// The model identifier of a model identifier or instance name.
pub fn model_id(alias: &str) -> Option<&'static str> {
    MODELS
        .iter()
        .find(|(m, i)| *m == alias || *i == alias)
        .map(|(m, _)| *m)
}

fn aliases() -> Vec<&'static str> {
    MODELS.iter().flat_map(|(m, i)| [*m, *i]).collect()
}

/// Up to four candidates close to `word` (case ignored), the closest first.
fn close_list<'a>(word: &str, candidates: impl IntoIterator<Item = &'a str>) -> Vec<&'a str> {
    let w = word.to_lowercase();
    let mut scored: Vec<(f64, &str)> = candidates
        .into_iter()
        .map(|c| (strsim::normalized_levenshtein(&w, &c.to_lowercase()), c))
        .filter(|(score, _)| *score >= 0.5)
        .collect();
    scored.sort_by(|a, b| b.0.total_cmp(&a.0));
    scored.iter().take(4).map(|(_, c)| *c).collect()
}

/// `" (did you mean a, b?)"` for the candidates close to `word` (case ignored), else empty.
pub fn close_matches<'a>(word: &str, candidates: impl IntoIterator<Item = &'a str>) -> String {
    let hits = close_list(word, candidates);
    if hits.is_empty() {
        String::new()
    } else {
        format!(" (did you mean {}?)", hits.join(", "))
    }
}

fn known(table: &toml::Table, keys: &[&str], place: &str) -> Result<(), String> {
    match table.keys().find(|k| !keys.contains(&k.as_str())) {
        Some(key) => Err(format!(
            "{place}: unknown key {key:?}{}",
            close_matches(key, keys.iter().copied())
        )),
        None => Ok(()),
    }
}

fn merge(base: &toml::Table, over: &toml::Table) -> toml::Table {
    let mut out = base.clone();
    for (key, value) in over {
        let merged = match (out.get(key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => toml::Value::Table(merge(b, o)),
            _ => value.clone(),
        };
        out.insert(key.clone(), merged);
    }
    out
}

fn number(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Float(f) => Some(*f),
        toml::Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

fn to_value(where_: &str, key: &str, v: &toml::Value) -> Result<Value, String> {
    Ok(match v {
        toml::Value::Float(f) => Value::Real(*f),
        toml::Value::Integer(i) => Value::Integer(
            i32::try_from(*i).map_err(|_| format!("{where_}.{key} must fit in i32, was {i}"))?,
        ),
        toml::Value::Boolean(b) => Value::Boolean(*b),
        toml::Value::String(s) => Value::String(s.clone()),
        other => {
            return Err(format!(
                "{where_}.{key} must be a number, boolean or string, was {other}"
            ));
        }
    })
}

fn table_values(sc: &toml::Table, name: &str, key: &str) -> Result<Vec<(String, Value)>, String> {
    match sc.get(key) {
        None => Ok(Vec::new()),
        Some(toml::Value::Table(t)) => t
            .iter()
            .map(|(k, v)| Ok((k.clone(), to_value(&format!("{name}.{key}"), k, v)?)))
            .collect(),
        Some(other) => Err(format!(
            "scenario {name:?}: {key} must be a table, was {other}"
        )),
    }
}

fn numbers(sc: &toml::Table, name: &str, key: &str, len: usize) -> Result<Vec<f64>, String> {
    let bad = || format!("scenario {name:?}: {key} needs {len} numbers");
    let arr = sc
        .get(key)
        .and_then(toml::Value::as_array)
        .ok_or_else(bad)?;
    let out: Vec<f64> = arr.iter().filter_map(number).collect();
    if out.len() != len || arr.len() != len {
        return Err(bad());
    }
    Ok(out)
}

fn set_table(sc: &toml::Table, name: &str) -> Result<Vec<Override>, String> {
    let mut out: Vec<Override> = Vec::new();
    let Some(set) = sc.get("set") else {
        return Ok(out);
    };
    let toml::Value::Table(set) = set else {
        return Err(format!("scenario {name:?}: set must be a table"));
    };
    for (alias, values) in set {
        let model = model_id(alias).ok_or_else(|| {
            format!(
                "scenario {name:?}: set.{alias}: unknown model{}",
                close_matches(alias, aliases())
            )
        })?;
        let toml::Value::Table(values) = values else {
            return Err(format!(
                "scenario {name:?}: set.{alias} must be a table of parameter values"
            ));
        };
        for (k, v) in values {
            let value = to_value(&format!("{name}.set.{alias}"), k, v)?;
            put(&mut out, model, k, value);
        }
    }
    Ok(out)
}

/// Set `model.name` to `value`: in place when already there, else appended.
fn put(set: &mut Vec<Override>, model: &str, name: &str, value: Value) {
    match set.iter_mut().find(|o| o.model == model && o.name == name) {
        Some(o) => o.value = value,
        None => set.push(Override {
            model: model.to_owned(),
            name: name.to_owned(),
            value,
        }),
    }
}

fn put_table(table: &mut Vec<(String, Value)>, name: &str, value: Value) {
    match table.iter_mut().find(|(k, _)| k == name) {
        Some((_, v)) => *v = value,
        None => table.push((name.to_owned(), value)),
    }
}

/// A value as scripts/cosim.py quotes it in messages (`repr`): strings in single quotes.
fn shown(v: &Value) -> String {
    match v {
        Value::String(s) => format!("'{s}'"),
        Value::Boolean(b) => (if *b { "True" } else { "False" }).to_owned(),
        Value::Real(r) => format!("{r:?}"),
        other => other.to_string(),
    }
}

/// `raw` (a command line's text or a TOML value) as the type the model description declares for
/// `model.name`; only parameters and inputs can be given values.
pub fn typed_value(models: &Models, model: &str, name: &str, raw: &Value) -> Result<Value, String> {
    let var = models.of(model).variable(name).map_err(|e| e.to_string())?;
    let full = format!("{model}.{name}");
    if var.variability == Variability::Constant {
        return Err(format!(
            "{full} is a constant; only parameters and inputs can be set"
        ));
    }
    if !matches!(var.causality, Causality::Parameter | Causality::Input) {
        let kind = match var.causality {
            Causality::CalculatedParameter => "a calculatedParameter",
            Causality::Output => "an output",
            Causality::Independent => "an independent",
            _ => "a local",
        };
        return Err(format!(
            "{full} is {kind}; only parameters and inputs can be set"
        ));
    }
    let article = if matches!(var.var_type, VarType::Integer | VarType::Enumeration) {
        "an"
    } else {
        "a"
    };
    let bad = || format!("{full} is {article} {}, was {}", var.var_type, shown(raw));
    let text = match raw {
        Value::String(s) => Some(s.trim()),
        _ => None,
    };
    Ok(match var.var_type {
        VarType::Real => match raw {
            Value::Real(v) => Value::Real(*v),
            Value::Integer(v) => Value::Real(f64::from(*v)),
            _ => Value::Real(text.and_then(|t| t.parse().ok()).ok_or_else(bad)?),
        },
        VarType::Integer | VarType::Enumeration => match raw {
            Value::Integer(v) => Value::Integer(*v),
            Value::Real(v)
                if v.fract() == 0.0 && *v >= f64::from(i32::MIN) && *v <= f64::from(i32::MAX) =>
            {
                Value::Integer(*v as i32)
            }
            _ => Value::Integer(text.and_then(|t| t.parse().ok()).ok_or_else(bad)?),
        },
        VarType::Boolean => match (raw, text.map(str::to_lowercase).as_deref()) {
            (Value::Boolean(b), _) => Value::Boolean(*b),
            (Value::Integer(i @ (0 | 1)), _) => Value::Boolean(*i == 1),
            (_, Some("true" | "1" | "yes" | "on")) => Value::Boolean(true),
            (_, Some("false" | "0" | "no" | "off")) => Value::Boolean(false),
            _ => {
                return Err(format!(
                    "{full} is a Boolean (true/false), was {}",
                    shown(raw)
                ));
            }
        },
        VarType::String => match raw {
            Value::String(s) => Value::String(s.clone()),
            other => Value::String(other.to_string()),
        },
    })
}

/// `MODEL.VARIABLE` (model `arm_nmpc`/`controller` or `two_link_arm`/`plant`) or a bare `VARIABLE`
/// (every FMU that has it) as `[(model, variable)]`; an unknown name lists the close matches.
pub fn resolve_name(models: &Models, name: &str) -> Result<Vec<(&'static str, String)>, String> {
    if let Some((alias, var)) = name.split_once('.') {
        let model = model_id(alias).ok_or_else(|| {
            format!(
                "unknown model {alias:?} in {name:?}{}; names are arm_nmpc.VARIABLE or \
                 two_link_arm.VARIABLE (or controller., plant.)",
                close_matches(alias, aliases())
            )
        })?;
        if !models.has(model, var) {
            return Err(format!(
                "{model} has no variable {var:?}{}",
                close_matches(var, models.names(model))
            ));
        }
        return Ok(vec![(model, var.to_owned())]);
    }
    let found: Vec<(&'static str, String)> = MODELS
        .iter()
        .filter(|(m, _)| models.has(m, name))
        .map(|(m, _)| (*m, name.to_owned()))
        .collect();
    if found.is_empty() {
        let mut bare: Vec<&str> = MODELS.iter().flat_map(|(m, _)| models.names(m)).collect();
        bare.sort_unstable();
        bare.dedup();
        let close = close_list(name, bare);
        let hits: Vec<String> = close
            .iter()
            .flat_map(|v| {
                MODELS
                    .iter()
                    .filter(|(m, _)| models.has(m, v))
                    .map(move |(m, _)| format!("{m}.{v}"))
            })
            .collect();
        let hint = if hits.is_empty() {
            String::new()
        } else {
            format!(" (did you mean {}?)", hits.join(", "))
        };
        return Err(format!("no FMU has a variable {name:?}{hint}"));
    }
    Ok(found)
}

/// `--set NAME=VALUE` arguments as overrides (values still text), names resolved and values
/// checked against their types.
pub fn parse_set(models: &Models, items: &[String]) -> Result<Vec<Override>, String> {
    let mut out = Vec::new();
    for item in items {
        let Some((name, value)) = item.split_once('=').filter(|(n, _)| !n.trim().is_empty()) else {
            return Err(format!(
                "--set {item:?}: expected NAME=VALUE, e.g. arm_nmpc.horizon=25"
            ));
        };
        for (model, var) in resolve_name(models, name.trim())? {
            let raw = Value::String(value.to_owned());
            typed_value(models, model, &var, &raw)?;
            put(&mut out, model, &var, raw);
        }
    }
    Ok(out)
}

impl Scenario {
    fn from_merged(name: &str, sc: &toml::Table) -> Result<Scenario, String> {
        known(sc, &SCENARIO_KEYS, &format!("scenario {name:?}"))?;
        let x0 = numbers(sc, name, "x0", 4)?;
        let target = numbers(sc, name, "target", 2)?;
        let obstacles = sc
            .get("obstacles")
            .and_then(toml::Value::as_array)
            .ok_or_else(|| format!("scenario {name:?}: obstacles must be an array of [x, y, r]"))?
            .iter()
            .map(|o| {
                let c: Vec<f64> = o
                    .as_array()
                    .map(|a| a.iter().filter_map(number).collect())
                    .unwrap_or_default();
                <[f64; 3]>::try_from(c.as_slice())
                    .map_err(|_| format!("scenario {name:?}: obstacle {o} is not [x, y, r]"))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let motion = parse_motion(sc, name, obstacles.len())?;
        let targets = triples(
            sc.get("targets"),
            &format!("scenario {name:?}: targets ([t, theta1, theta2])"),
        )?;
        let times: Vec<f64> = targets.iter().map(|e| e[0]).collect();
        if !increasing(&times, false) {
            return Err(format!(
                "scenario {name:?}: targets' times must be >= 0 and increasing"
            ));
        }
        let controller = table_values(sc, name, "controller")?;
        let dt = controller
            .iter()
            .find(|(k, _)| k == "dt")
            .and_then(|(_, v)| v.as_f64())
            .ok_or_else(|| format!("scenario {name:?}: controller.dt is missing"))?;
        let stop_time = sc
            .get("stop_time")
            .and_then(number)
            .filter(|t| *t > 0.0)
            .ok_or_else(|| format!("scenario {name:?}: stop_time must be a positive number"))?;
        let expect = table_values(sc, name, "expect")?;
        if let Some((key, _)) = expect
            .iter()
            .find(|(k, _)| !EXPECTATIONS.contains(&k.as_str()))
        {
            return Err(format!(
                "scenario {name:?}: expect: unknown key {key:?}{}",
                close_matches(key, EXPECTATIONS)
            ));
        }
        Ok(Scenario {
            name: name.to_owned(),
            title: sc
                .get("title")
                .and_then(toml::Value::as_str)
                .unwrap_or(name)
                .to_owned(),
            stop_time,
            x0: [x0[0], x0[1], x0[2], x0[3]],
            target: [target[0], target[1]],
            obstacles,
            motion,
            targets,
            arm: table_values(sc, name, "arm")?,
            controller,
            expect,
            set: set_table(sc, name)?,
            dt,
        })
    }

    /// A controller parameter of the scenario as f64 (`q1`, `u1_max`, ...).
    pub fn controller_number(&self, key: &str) -> Result<f64, String> {
        self.controller
            .iter()
            .find(|(k, _)| k == key)
            .and_then(|(_, v)| v.as_f64())
            .ok_or_else(|| format!("scenario {:?}: controller.{key} is missing", self.name))
    }

    /// `obstacle_count` and `obstacle_x/y/r`, `obstacle2_x/y/r`, ... (the same names in both FMUs),
    /// and the start velocity `obstacle_vx/vy`, ... of each obstacle that `motion` moves.
    pub fn obstacle_parameters(&self) -> Vec<(String, Value)> {
        let count = i32::try_from(self.obstacles.len()).unwrap_or(i32::MAX);
        let mut out = vec![("obstacle_count".to_owned(), Value::Integer(count))];
        for (i, [x, y, r]) in self.obstacles.iter().enumerate() {
            for (axis, v) in [("x", x), ("y", y), ("r", r)] {
                out.push((arm_model::obstacle::name(i, axis), Value::Real(*v)));
            }
        }
        for m in &self.motion {
            let i = m.obstacle - 1;
            let [_, _, _, vx, vy] = self.segments(i)[0];
            out.push((arm_model::obstacle::name(i, "vx"), Value::Real(vx)));
            out.push((arm_model::obstacle::name(i, "vy"), Value::Real(vy)));
        }
        out
    }

    /// Obstacle `i`'s (0-based) motion as segments `[t, x, y, vx, vy]`, as `segments` of cosim.py:
    /// straight to each waypoint in turn, then at `velocity`.
    pub fn segments(&self, i: usize) -> Vec<[f64; 5]> {
        let [x, y, _] = self.obstacles[i];
        let none = Motion {
            obstacle: i + 1,
            velocity: [0.0; 2],
            waypoints: Vec::new(),
        };
        let m = self
            .motion
            .iter()
            .find(|m| m.obstacle == i + 1)
            .unwrap_or(&none);
        let mut points = vec![[0.0, x, y]];
        points.extend(m.waypoints.iter().copied());
        let mut out: Vec<[f64; 5]> = points
            .windows(2)
            .map(|w| {
                let ([t0, x0, y0], [t1, x1, y1]) = (w[0], w[1]);
                [t0, x0, y0, (x1 - x0) / (t1 - t0), (y1 - y0) / (t1 - t0)]
            })
            .collect();
        let [t, x, y] = points[points.len() - 1];
        out.push([t, x, y, m.velocity[0], m.velocity[1]]);
        out
    }

    /// The target at the start: `targets`' entry at t = 0, else `target`.
    pub fn initial_target(&self) -> [f64; 2] {
        match self.targets.first() {
            Some(&[0.0, a, b]) => [a, b],
            _ => self.target,
        }
    }

    /// The target convergence is measured to: the last of `targets`, else `target`.
    pub fn final_target(&self) -> [f64; 2] {
        self.targets.last().map_or(self.target, |&[_, a, b]| [a, b])
    }

    /// What the harness sets at each communication point before stepping, as `events` of
    /// cosim.py: each obstacle's position and velocity at each waypoint (both FMUs), each target
    /// change (the controller).
    pub fn events(&self) -> Result<Events, String> {
        let mut out = Events::new();
        let dt = self.dt;
        let step = |t: f64, what: &str| {
            let k = (t / dt).round();
            if (k * dt - t).abs() > 1e-9 * t.max(1.0) {
                return Err(format!(
                    "scenario {:?}: {what} at t = {t} s is not a multiple of dt = {dt}",
                    self.name
                ));
            }
            Ok(k as usize)
        };
        for i in 0..self.obstacles.len() {
            for [t, x, y, vx, vy] in self.segments(i).into_iter().skip(1) {
                let k = step(t, &format!("obstacle {}'s waypoint", i + 1))?;
                for (model, _) in MODELS {
                    let e = out.entry(k).or_default();
                    for (c, v) in [("x", x), ("y", y), ("vx", vx), ("vy", vy)] {
                        e.push((model, arm_model::obstacle::name(i, c), v));
                    }
                }
            }
        }
        for &[t, a, b] in &self.targets {
            if t > 0.0 {
                let e = out.entry(step(t, "a target change")?).or_default();
                e.push((MODELS[0].0, "target_theta1".into(), a));
                e.push((MODELS[0].0, "target_theta2".into(), b));
            }
        }
        Ok(out)
    }

    /// The controller's parameters (without its measurement inputs and `set`), as
    /// `controller_parameters` of cosim.py: controller table, arm, obstacles, target,
    /// delay_compensation.
    pub fn controller_parameters(&self, delay_compensation: bool) -> Vec<(String, Value)> {
        let mut out = self.controller.clone();
        out.extend(self.arm.iter().cloned());
        out.extend(self.obstacle_parameters());
        let [a, b] = self.initial_target();
        out.push(("target_theta1".into(), Value::Real(a)));
        out.push(("target_theta2".into(), Value::Real(b)));
        out.push((
            "delay_compensation".into(),
            Value::Boolean(delay_compensation),
        ));
        out
    }

    /// The plant's parameters: arm, obstacles and `theta1_0 .. omega2_0` from x0 (without `set`).
    pub fn plant_parameters(&self) -> Vec<(String, Value)> {
        let mut out = self.arm.clone();
        out.extend(self.obstacle_parameters());
        for (n, v) in STATE.iter().zip(self.x0) {
            out.push((format!("{n}_0"), Value::Real(v)));
        }
        out
    }

    /// The `set` values of one FMU, which the closed loop applies after its own parameters.
    pub fn overrides(&self, model: &str) -> Vec<(String, Value)> {
        self.set
            .iter()
            .filter(|o| o.model == model)
            .map(|o| (o.name.clone(), o.value.clone()))
            .collect()
    }

    /// An explicit `arm_nmpc.delay_compensation`, if the scenario sets one.
    pub fn delay_compensation_set(&self) -> Option<bool> {
        self.set
            .iter()
            .find(|o| o.model == MODELS[0].0 && o.name == "delay_compensation")
            .and_then(|o| match o.value {
                Value::Boolean(b) => Some(b),
                _ => None,
            })
    }

    /// This scenario with `extra` applied on top of its own `set` table, every name and value the
    /// harness gives either FMU checked against its model description and typed, and the fields
    /// the checks read made to agree with what the FMUs get (cosim.py's `prepare`, rule for rule):
    /// `arm_nmpc.target_theta1/2` becomes the target, `two_link_arm.theta1_0 .. omega2_0` the start,
    /// other controller parameters not derived by the harness enter the `controller` table;
    /// obstacles and arm parameters stay per FMU.
    pub fn prepare(&self, extra: &[Override], models: &Models) -> Result<Scenario, String> {
        let mut sc = self.clone();
        let place = format!("scenario {:?}", sc.name);
        for o in extra {
            put(&mut sc.set, &o.model, &o.name, o.value.clone());
        }
        for o in &mut sc.set {
            if !models.has(&o.model, &o.name) {
                return Err(format!(
                    "{place}: set: {} has no variable {:?}{}",
                    o.model,
                    o.name,
                    close_matches(&o.name, models.names(&o.model))
                ));
            }
            o.value = typed_value(models, &o.model, &o.name, &o.value)?;
        }
        let ctrl = MODELS[0].0;
        for (key, table, targets) in [
            ("controller", &sc.controller, &[ctrl][..]),
            ("arm", &sc.arm, &[MODELS[0].0, MODELS[1].0][..]),
        ] {
            for (name, value) in table {
                for model in targets {
                    if !models.has(model, name) {
                        return Err(format!(
                            "{place}: {key}.{name} is not a variable of {model}{}",
                            close_matches(name, models.names(model))
                        ));
                    }
                    typed_value(models, model, name, value)?;
                }
            }
        }
        for (model, _) in MODELS {
            if let Some((name, _)) = sc
                .obstacle_parameters()
                .into_iter()
                .find(|(n, _)| !models.has(model, n))
            {
                return Err(format!(
                    "{place}: {} obstacles are more than {model} takes (it has no {name:?})",
                    sc.obstacles.len()
                ));
            }
        }
        let obstacle_names: Vec<String> = sc
            .obstacle_parameters()
            .into_iter()
            .map(|(n, _)| n)
            .collect();
        for o in sc.set.clone() {
            let n = o.name.as_str();
            if o.model == ctrl {
                let is_parameter = models
                    .of(ctrl)
                    .variable(n)
                    .is_ok_and(|v| v.causality == Causality::Parameter);
                if let Some(i) = ["target_theta1", "target_theta2"]
                    .iter()
                    .position(|t| *t == n)
                {
                    sc.target[i] = o.value.as_f64().unwrap_or(f64::NAN);
                } else if is_parameter
                    && !DERIVED_BY_HARNESS.contains(&n)
                    && !STATE.contains(&n)
                    && !sc.arm.iter().any(|(k, _)| k == n)
                    && !obstacle_names.iter().any(|k| k == n)
                    && !n.starts_with("obstacle")
                {
                    put_table(&mut sc.controller, n, o.value.clone());
                    if n == "dt" {
                        sc.dt = o.value.as_f64().unwrap_or(f64::NAN);
                    }
                }
            } else if let Some(i) = STATE.iter().position(|s| format!("{s}_0") == n) {
                sc.x0[i] = o.value.as_f64().unwrap_or(f64::NAN);
            }
        }
        Ok(sc)
    }

    /// The `set` values as `model.name=value` words (empty when none), as cosim.py prints them.
    pub fn describe_set(&self) -> String {
        // grouped by model in order of first appearance, as cosim.py's nested dicts iterate
        let mut models: Vec<&str> = Vec::new();
        for o in &self.set {
            if !models.contains(&o.model.as_str()) {
                models.push(&o.model);
            }
        }
        models
            .iter()
            .flat_map(|m| self.set.iter().filter(move |o| o.model == *m))
            .map(|o| format!("{}.{}={}", o.model, o.name, py_str(&o.value)))
            .collect::<Vec<_>>()
            .join(" ")
    }
}

/// Python's `str` of a typed value (`True`, `25`, `1.2`).
fn py_str(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        other => shown(other),
    }
}

impl ScenarioFile {
    /// Parse the text of a scenario file over the built-in defaults.
    pub fn parse(text: &str) -> Result<ScenarioFile, String> {
        let builtin: toml::Table = BUILTIN
            .parse()
            .map_err(|e| format!("built-in scripts/scenarios.toml: {e}"))?;
        let Some(toml::Value::Table(builtin_common)) = builtin.get("common") else {
            return Err("built-in scripts/scenarios.toml has no [common]".into());
        };
        ScenarioFile::parse_over(text, builtin_common)
    }

    /// Parse the text of a scenario file whose scenarios start from `defaults`.
    pub fn parse_over(text: &str, defaults: &toml::Table) -> Result<ScenarioFile, String> {
        let data = text
            .parse::<toml::Table>()
            .map_err(|e| format!("not valid TOML: {}", one_line(&e.to_string())))?;
        known(&data, &FILE_KEYS, "top level")?;
        let common = match data.get("common") {
            None => defaults.clone(),
            Some(toml::Value::Table(t)) => {
                known(t, &SCENARIO_KEYS, "[common]")?;
                merge(defaults, t)
            }
            Some(_) => return Err("common must be a table".into()),
        };
        let own = match data.get("scenario") {
            Some(toml::Value::Table(own)) if !own.is_empty() => own,
            _ => return Err("no [scenario.NAME] table".into()),
        };
        let mut scenarios = Vec::new();
        for (name, table) in own {
            let toml::Value::Table(table) = table else {
                return Err(format!("scenario {name:?} must be a table"));
            };
            known(table, &SCENARIO_KEYS, &format!("scenario {name:?}"))?;
            scenarios.push(Scenario::from_merged(name, &merge(&common, table))?);
        }
        let default = match data.get("default") {
            None => scenarios[0].name.clone(),
            Some(toml::Value::String(s)) => s.clone(),
            Some(other) => return Err(format!("default must be a scenario name, was {other}")),
        };
        if !scenarios.iter().any(|s| s.name == default) {
            return Err(format!(
                "default scenario {default:?} is not defined{}",
                close_matches(&default, scenarios.iter().map(|s| s.name.as_str()))
            ));
        }
        Ok(ScenarioFile { scenarios, default })
    }

    /// Read and parse a scenario file; errors name the path.
    pub fn read(path: &Path) -> Result<ScenarioFile, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        ScenarioFile::parse(&text).map_err(|e| format!("{}: {e}", path.display()))
    }

    /// A scenario by name (`None`: the default), or an error listing the known names.
    pub fn get(&self, name: Option<&str>) -> Result<&Scenario, String> {
        let name = name.unwrap_or(&self.default);
        self.scenarios
            .iter()
            .find(|s| s.name == name)
            .ok_or_else(|| {
                let known: Vec<&str> = self.scenarios.iter().map(|s| s.name.as_str()).collect();
                format!(
                    "no scenario {name:?}{}; known: {}",
                    close_matches(name, known.iter().copied()),
                    known.join(", ")
                )
            })
    }
}

/// A multi-line parser message on one line.
fn one_line(text: &str) -> String {
    text.split_whitespace().collect::<Vec<_>>().join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    const FILE: &str = r#"
default = "a"
[common]
stop_time = 30.0
x0 = [1.0, 0.0, 2.0, 0.0]
target = [-1.0, -2.0]
obstacles = [[0.75, 0.0, 0.4]]
[common.arm]
L1 = 1.0
convention = 0
[common.controller]
horizon = 20
q1 = 1.0
dt = 0.1
[scenario.a]
title = "t"
paper_claim = "p"
note = "n"
controller = { q1 = 15.0 }
[scenario."b.x"]
title = "t"
paper_claim = "p"
note = "n"
obstacles = []
arm = { convention = 1 }
expect = { converged = true }
"#;

    #[test]
    fn scenarios_merge_over_common_key_by_key() {
        let f = ScenarioFile::parse_over(FILE, &toml::Table::new()).unwrap();
        assert_eq!(f.default, "a");
        let a = f.get(None).unwrap();
        assert_eq!(a.controller_number("q1").unwrap(), 15.0);
        assert_eq!(a.controller_number("horizon").unwrap(), 20.0);
        assert_eq!(a.dt, 0.1);
        let b = f.get(Some("b.x")).unwrap();
        assert_eq!(b.controller_number("q1").unwrap(), 1.0);
        assert_eq!(
            b.arm,
            vec![
                ("L1".into(), Value::Real(1.0)),
                ("convention".into(), Value::Integer(1))
            ]
        );
        assert_eq!(
            b.obstacle_parameters(),
            vec![("obstacle_count".into(), Value::Integer(0))]
        );
        assert_eq!(b.expect, vec![("converged".into(), Value::Boolean(true))]);
        let p = a.plant_parameters();
        assert!(p.contains(&("theta2_0".into(), Value::Real(2.0))));
        assert!(p.contains(&("obstacle_r".into(), Value::Real(0.4))));
        let c = a.controller_parameters(true);
        assert_eq!(
            c.last().unwrap(),
            &("delay_compensation".into(), Value::Boolean(true))
        );
        assert!(f.get(Some("zz")).unwrap_err().contains("known: a, b.x"));
    }

    #[test]
    fn a_user_file_needs_only_the_parameters_that_differ() {
        let f = ScenarioFile::parse(
            "[scenario.mine]\nstop_time = 2.0\ncontroller = { horizon = 25 }\n\
             set = { plant = { M2 = 1.2 } }\n",
        )
        .unwrap();
        assert_eq!(f.default, "mine");
        let sc = f.get(None).unwrap();
        assert_eq!(sc.title, "mine");
        assert_eq!(sc.stop_time, 2.0);
        assert_eq!(sc.controller_number("horizon").unwrap(), 25.0);
        // everything else from the built-in [common]
        assert_eq!(sc.controller_number("u1_max").unwrap(), 10.0);
        assert_eq!(sc.obstacles, vec![[0.75, 0.0, 0.4]]);
        assert_eq!(
            sc.set,
            vec![Override {
                model: "two_link_arm".into(),
                name: "M2".into(),
                value: Value::Real(1.2)
            }]
        );
    }

    #[test]
    fn unknown_keys_and_bad_files_are_refused_with_close_matches() {
        let e = ScenarioFile::parse("[scenario.a]\ncontoller = { horizon = 2 }\n").unwrap_err();
        assert!(
            e.contains("unknown key \"contoller\" (did you mean controller?)"),
            "{e}"
        );
        let e = ScenarioFile::parse("[scenario.a]\nexpect = { convergd = true }\n").unwrap_err();
        assert!(e.contains("did you mean converged"), "{e}");
        let e = ScenarioFile::parse("[scenario.a]\nset = { plnt = { M2 = 1.0 } }\n").unwrap_err();
        assert!(e.contains("unknown model (did you mean plant"), "{e}");
        assert!(
            ScenarioFile::parse("x = [")
                .unwrap_err()
                .starts_with("not valid TOML")
        );
        assert!(ScenarioFile::parse("default = \"b\"\n[scenario.a]\n").is_err());
        assert!(ScenarioFile::parse("[common]\n").is_err());
    }

    #[test]
    fn motion_and_targets_become_segments_start_values_and_events() {
        let f = ScenarioFile::parse(
            "[scenario.m]\nobstacles = [[0.75, 0.0, 0.4], [-1.0, 2.0, 0.2]]\n\
             motion = [{ obstacle = 2, waypoints = [[1.0, -1.0, 1.0]], velocity = [0.5, 0.0] }]\n\
             targets = [[0.0, 3.0, 3.0], [2.0, -1.5, -1.5]]\n",
        )
        .unwrap();
        let sc = f.get(None).unwrap();
        assert_eq!(
            sc.segments(1),
            vec![[0.0, -1.0, 2.0, 0.0, -1.0], [1.0, -1.0, 1.0, 0.5, 0.0]]
        );
        assert_eq!(sc.segments(0), vec![[0.0, 0.75, 0.0, 0.0, 0.0]]);
        assert_eq!(
            (sc.initial_target(), sc.final_target()),
            ([3.0, 3.0], [-1.5, -1.5])
        );
        let p = sc.obstacle_parameters();
        assert!(p.contains(&("obstacle2_vy".into(), Value::Real(-1.0))));
        let e = sc.events().unwrap();
        assert_eq!(e.keys().copied().collect::<Vec<_>>(), vec![10, 20]);
        assert_eq!(e[&10].len(), 8);
        assert_eq!(e[&10][2], ("arm_nmpc", "obstacle2_vx".to_string(), 0.5));
        assert_eq!(
            e[&20],
            vec![
                ("arm_nmpc", "target_theta1".to_string(), -1.5),
                ("arm_nmpc", "target_theta2".to_string(), -1.5)
            ]
        );
        let bad = ScenarioFile::parse("[scenario.m]\nmotion = [{ obstacle = 3 }]\n").unwrap_err();
        assert!(
            bad.contains("obstacle must name one of obstacles 1..1 once"),
            "{bad}"
        );
    }

    #[test]
    fn the_project_scenario_file_parses() {
        let path = Path::new(env!("ARM_NMPC_ROOT")).join("scripts/scenarios.toml");
        let f = ScenarioFile::read(&path).unwrap();
        assert!(f.scenarios.len() >= 5);
        assert!(f.get(None).is_ok());
    }
}
