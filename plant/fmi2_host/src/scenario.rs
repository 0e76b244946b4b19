//! The closed-loop scenarios of scripts/scenarios.toml, read the way scripts/cosim.py reads them:
//! every `[scenario.NAME]` table merged over `[common]` (nested tables merged key by key), then the
//! parameters of each FMU derived from it with the same names and order as the Python harness.
#![forbid(unsafe_code)]

use std::path::Path;

use crate::description::Value;

/// The state names, in the order of `x0` and of the plant outputs.
pub const STATE: [&str; 4] = ["theta1", "omega1", "theta2", "omega2"];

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
    /// `[x, y, r]` circles.
    pub obstacles: Vec<[f64; 3]>,
    /// `arm` table: L1, L2, M1, M2, g, convention (passed to both FMUs).
    pub arm: Vec<(String, Value)>,
    /// `controller` table: arm_nmpc parameter names as written.
    pub controller: Vec<(String, Value)>,
    /// `expect` table.
    pub expect: Vec<(String, Value)>,
    /// Controller communication step `controller.dt` \[s\].
    pub dt: f64,
}

/// A scenario file: its scenarios in file order and the default name.
#[derive(Debug, Clone)]
pub struct ScenarioFile {
    pub scenarios: Vec<Scenario>,
    pub default: String,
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

impl Scenario {
    fn from_merged(name: &str, sc: &toml::Table) -> Result<Scenario, String> {
        for key in ["title", "paper_claim", "note"] {
            if !sc.contains_key(key) {
                return Err(format!("scenario {name:?} has no {key:?}"));
            }
        }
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
        let controller = table_values(sc, name, "controller")?;
        let dt = controller
            .iter()
            .find(|(k, _)| k == "dt")
            .and_then(|(_, v)| v.as_f64())
            .ok_or_else(|| format!("scenario {name:?}: controller.dt is missing"))?;
        let stop_time = sc
            .get("stop_time")
            .and_then(number)
            .ok_or_else(|| format!("scenario {name:?}: stop_time is missing"))?;
        Ok(Scenario {
            name: name.to_owned(),
            title: sc
                .get("title")
                .and_then(toml::Value::as_str)
                .unwrap_or_default()
                .to_owned(),
            stop_time,
            x0: [x0[0], x0[1], x0[2], x0[3]],
            target: [target[0], target[1]],
            obstacles,
            arm: table_values(sc, name, "arm")?,
            controller,
            expect: table_values(sc, name, "expect")?,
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

    /// `obstacle_count` and `obstacle_x/y/r`, `obstacle2_x/y/r`, ... (the same names in both FMUs).
    pub fn obstacle_parameters(&self) -> Vec<(String, Value)> {
        let count = i32::try_from(self.obstacles.len()).unwrap_or(i32::MAX);
        let mut out = vec![("obstacle_count".to_owned(), Value::Integer(count))];
        for (i, [x, y, r]) in self.obstacles.iter().enumerate() {
            let prefix = if i == 0 {
                "obstacle".to_owned()
            } else {
                format!("obstacle{}", i + 1)
            };
            for (axis, v) in [("x", x), ("y", y), ("r", r)] {
                out.push((format!("{prefix}_{axis}"), Value::Real(*v)));
            }
        }
        out
    }

    /// The controller's parameters (without its measurement inputs), as `controller_parameters`
    /// of cosim.py: controller table, arm, obstacles, target, delay_compensation.
    pub fn controller_parameters(&self, delay_compensation: bool) -> Vec<(String, Value)> {
        let mut out = self.controller.clone();
        out.extend(self.arm.iter().cloned());
        out.extend(self.obstacle_parameters());
        out.push(("target_theta1".into(), Value::Real(self.target[0])));
        out.push(("target_theta2".into(), Value::Real(self.target[1])));
        out.push((
            "delay_compensation".into(),
            Value::Boolean(delay_compensation),
        ));
        out
    }

    /// The plant's parameters: arm, obstacles and `theta1_0 .. omega2_0` from x0.
    pub fn plant_parameters(&self) -> Vec<(String, Value)> {
        let mut out = self.arm.clone();
        out.extend(self.obstacle_parameters());
        for (n, v) in STATE.iter().zip(self.x0) {
            out.push((format!("{n}_0"), Value::Real(v)));
        }
        out
    }
}

impl ScenarioFile {
    /// Parse the text of a scenario file.
    pub fn parse(text: &str) -> Result<ScenarioFile, String> {
        let data: toml::Table = text.parse().map_err(|e| format!("not TOML: {e}"))?;
        let common = match data.get("common") {
            Some(toml::Value::Table(t)) => t.clone(),
            _ => return Err("no [common] table".into()),
        };
        let Some(toml::Value::Table(own)) = data.get("scenario") else {
            return Err("no [scenario.*] tables".into());
        };
        let mut scenarios = Vec::new();
        for (name, table) in own {
            let toml::Value::Table(table) = table else {
                return Err(format!("scenario.{name} must be a table"));
            };
            scenarios.push(Scenario::from_merged(name, &merge(&common, table))?);
        }
        let default = data
            .get("default")
            .and_then(toml::Value::as_str)
            .ok_or("no default scenario name")?
            .to_owned();
        if !scenarios.iter().any(|s| s.name == default) {
            return Err(format!("default scenario {default:?} is not defined"));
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
                format!("no scenario {name:?}; known: {}", known.join(", "))
            })
    }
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
        let f = ScenarioFile::parse(FILE).unwrap();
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
    fn the_project_scenario_file_parses() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scripts/scenarios.toml");
        let f = ScenarioFile::read(&path).unwrap();
        assert!(f.scenarios.len() >= 5);
        assert!(f.get(None).is_ok());
    }
}
