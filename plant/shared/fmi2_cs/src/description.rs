//! The model description of an FMU as Rust data, and its `modelDescription.xml` text. Each FMU keeps
//! its variables in one table of [`Variable`]s that both its get/set dispatch and this writer use; a
//! test of each FMU compares the committed `modelDescription/<id>.xml` with [`ModelInfo::to_xml`], so
//! the XML and the binary cannot drift apart.
#![forbid(unsafe_code)]

use std::fmt::Write;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Causality {
    Parameter,
    Input,
    Output,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variability {
    Fixed,
    Tunable,
    Continuous,
    Discrete,
}

/// Type and start value. Outputs carry `None` starts (`initial="calculated"`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Start {
    Real(Option<f64>),
    Integer(Option<i32>),
    Boolean(Option<bool>),
}

impl Start {
    fn type_name(&self) -> &'static str {
        match self {
            Start::Real(_) => "Real",
            Start::Integer(_) => "Integer",
            Start::Boolean(_) => "Boolean",
        }
    }
}

/// One scalar variable.
#[derive(Debug, Clone, PartialEq)]
pub struct Variable {
    pub name: String,
    pub vr: u32,
    pub causality: Causality,
    pub variability: Variability,
    pub start: Start,
    /// unit name, one of [`UNITS`], "" for none
    pub unit: &'static str,
    pub description: String,
    /// Declared `min` (Real and Integer): the smallest value the FMU accepts.
    pub min: Option<f64>,
    /// Declared `max` (Real and Integer): the largest value the FMU accepts.
    pub max: Option<f64>,
    /// The enumeration type of an Integer parameter, declared as `<Enumeration declaredType=...>`.
    pub enumeration: Option<Enumeration>,
    /// What an output depends on in Initialization Mode (`InitialUnknowns`).
    pub initial_dependencies: InitialDependencies,
}

/// The knowns an output depends on in Initialization Mode: inputs and parameters (`initial="exact"`).
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum InitialDependencies {
    /// Every input and every parameter (written out as the full list of their indices).
    #[default]
    AllKnowns,
    /// Only the named variables.
    Only(Vec<String>),
}

/// An `<Enumeration>` simple type: named items with the integer values the FMU reads.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Enumeration {
    pub name: &'static str,
    pub description: &'static str,
    /// (name, value, description), values ascending and contiguous from the first
    pub items: Vec<(&'static str, i32, &'static str)>,
}

impl Enumeration {
    /// The smallest and largest item value.
    pub fn range(&self) -> (i32, i32) {
        let values = self.items.iter().map(|i| i.1);
        (values.clone().min().unwrap_or(0), values.max().unwrap_or(0))
    }
}

impl Variable {
    /// A variable with a description; `start` carries the type.
    pub fn new(
        name: impl Into<String>,
        vr: u32,
        causality: Causality,
        variability: Variability,
        start: Start,
        unit: &'static str,
        description: impl Into<String>,
    ) -> Variable {
        Variable {
            name: name.into(),
            vr,
            causality,
            variability,
            start,
            unit,
            description: description.into(),
            min: None,
            max: None,
            enumeration: None,
            initial_dependencies: InitialDependencies::AllKnowns,
        }
    }

    /// This Integer variable declared as an enumeration of `e`.
    pub fn enumerated(mut self, e: Enumeration) -> Variable {
        self.enumeration = Some(e);
        self
    }
}

/// The row constructors of a variable table. Each FMU builds its Real rows through these, so that a
/// table reads as `fixed("L1", VR_L1, 1.0, "m", "length of link 1")`.
impl Variable {
    /// `row(name, vr, start, unit, description)`: Real rows of this causality and variability
    /// with a start value (inputs, parameters).
    pub fn reals(
        causality: Causality,
        variability: Variability,
    ) -> impl Fn(&str, u32, f64, &'static str, &str) -> Variable {
        move |name, vr, start, unit, description| {
            let start = Start::Real(Some(start));
            Variable::new(name, vr, causality, variability, start, unit, description)
        }
    }

    /// `row(name, vr, unit, description)`: Real rows without a start value (outputs, which are
    /// `initial="calculated"`).
    pub fn calculated_reals(
        causality: Causality,
        variability: Variability,
    ) -> impl Fn(&str, u32, &'static str, &str) -> Variable {
        move |name, vr, unit, description| {
            let start = Start::Real(None);
            Variable::new(name, vr, causality, variability, start, unit, description)
        }
    }
}

/// Give the named variables their declared `[min, max]`. Panics on a name that is not in `v` (a
/// table error the description tests catch).
pub fn declare_ranges(v: &mut [Variable], ranges: &[(&str, (f64, f64))]) {
    for &(name, (min, max)) in ranges {
        let var = v
            .iter_mut()
            .find(|v| v.name == name)
            .unwrap_or_else(|| panic!("declare_ranges: no variable {name}"));
        var.min = Some(min);
        var.max = Some(max);
    }
}

/// A unit and its SI base-unit exponents (kg, m, s, rad).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Unit {
    pub name: &'static str,
    pub kg: i32,
    pub m: i32,
    pub s: i32,
    pub rad: i32,
}

/// Units of this project, with their base units.
pub const UNITS: &[Unit] = &[
    Unit {
        name: "N.m",
        kg: 1,
        m: 2,
        s: -2,
        rad: 0,
    },
    Unit {
        name: "rad",
        kg: 0,
        m: 0,
        s: 0,
        rad: 1,
    },
    Unit {
        name: "rad/s",
        kg: 0,
        m: 0,
        s: -1,
        rad: 1,
    },
    Unit {
        name: "m",
        kg: 0,
        m: 1,
        s: 0,
        rad: 0,
    },
    Unit {
        name: "m/s",
        kg: 0,
        m: 1,
        s: -1,
        rad: 0,
    },
    Unit {
        name: "m2",
        kg: 0,
        m: 2,
        s: 0,
        rad: 0,
    },
    Unit {
        name: "J",
        kg: 1,
        m: 2,
        s: -2,
        rad: 0,
    },
    Unit {
        name: "kg",
        kg: 1,
        m: 0,
        s: 0,
        rad: 0,
    },
    Unit {
        name: "m/s2",
        kg: 0,
        m: 1,
        s: -2,
        rad: 0,
    },
    Unit {
        name: "N.m.s/rad",
        kg: 1,
        m: 2,
        s: -1,
        rad: -1,
    },
    Unit {
        name: "s",
        kg: 0,
        m: 0,
        s: 1,
        rad: 0,
    },
    Unit {
        name: "1/rad2",
        kg: 0,
        m: 0,
        s: 0,
        rad: -2,
    },
    Unit {
        name: "s2/rad2",
        kg: 0,
        m: 0,
        s: 2,
        rad: -2,
    },
    Unit {
        name: "1",
        kg: 0,
        m: 0,
        s: 0,
        rad: 0,
    },
    Unit {
        name: "1/(N.m)2",
        kg: -2,
        m: -4,
        s: 4,
        rad: 0,
    },
];

/// What the `<fmiModelDescription>` says besides its variables.
#[derive(Debug, Clone)]
pub struct ModelInfo {
    pub model_identifier: &'static str,
    pub guid: &'static str,
    pub description: &'static str,
    /// Cargo's package version.
    pub version: &'static str,
    /// Cargo's package licence (an SPDX expression).
    pub license: &'static str,
    /// (name, description)
    pub log_categories: &'static [(&'static str, &'static str)],
    /// (start, stop, step) of `DefaultExperiment`
    pub default_experiment: (f64, f64, f64),
    pub can_handle_variable_step: bool,
    pub variables: Vec<Variable>,
}

/// `author` of every model description of this project.
pub const AUTHOR: &str = "The arm_nmpc developers";

/// `copyright` of every model description of this project, as the repository's LICENSE states it.
pub const COPYRIGHT: &str = "Copyright (c) The arm_nmpc developers";

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Shortest text that parses back to the same f64 (Rust's `{:?}` for floats).
fn real(v: f64) -> String {
    format!("{v:?}")
}

/// ` min=".." max=".."` of a variable (integers without a fraction), "" when undeclared.
fn range_attributes(v: &Variable) -> String {
    let text = |x: f64| match v.start {
        Start::Integer(_) => format!("{}", x as i64),
        _ => real(x),
    };
    let mut a = String::new();
    if let Some(min) = v.min {
        let _ = write!(a, r#" min="{}""#, text(min));
    }
    if let Some(max) = v.max {
        let _ = write!(a, r#" max="{}""#, text(max));
    }
    a
}

impl ModelInfo {
    /// The model description XML: outputs depend on no input at the same instant (`dependencies=""`),
    /// since every output is computed in `fmi2DoStep` (DESIGN.md section 6); in Initialization Mode
    /// each output lists its [`InitialDependencies`].
    pub fn to_xml(&self) -> String {
        let mut x = String::new();
        let w = &mut x;
        let b = |v: bool| if v { "true" } else { "false" };
        let _ = writeln!(w, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
        let _ = writeln!(
            w,
            r#"<fmiModelDescription fmiVersion="2.0" modelName="{id}" guid="{guid}"
  description="{d}"
  author="{author}" version="{v}" copyright="{copyright}" license="{license}"
  generationTool="arm_nmpc" variableNamingConvention="flat" numberOfEventIndicators="0">"#,
            id = self.model_identifier,
            guid = self.guid,
            d = escape(self.description),
            author = escape(AUTHOR),
            v = self.version,
            copyright = escape(COPYRIGHT),
            license = escape(self.license),
        );
        let _ = writeln!(
            w,
            r#"  <CoSimulation modelIdentifier="{}" canHandleVariableCommunicationStepSize="{}" canGetAndSetFMUstate="true" canSerializeFMUstate="true" canNotUseMemoryManagementFunctions="true" providesDirectionalDerivative="false"/>"#,
            self.model_identifier,
            b(self.can_handle_variable_step)
        );
        let used: Vec<&Unit> = UNITS
            .iter()
            .filter(|u| self.variables.iter().any(|v| v.unit == u.name))
            .collect();
        if !used.is_empty() {
            let _ = writeln!(w, "  <UnitDefinitions>");
            for u in used {
                let mut base = String::new();
                for (k, e) in [("kg", u.kg), ("m", u.m), ("s", u.s), ("rad", u.rad)] {
                    if e != 0 {
                        let _ = write!(base, r#" {k}="{e}""#);
                    }
                }
                if base.is_empty() {
                    let _ = writeln!(w, r#"    <Unit name="{}"/>"#, escape(u.name));
                } else {
                    let _ = writeln!(
                        w,
                        r#"    <Unit name="{}"><BaseUnit{base}/></Unit>"#,
                        escape(u.name)
                    );
                }
            }
            let _ = writeln!(w, "  </UnitDefinitions>");
        }
        let enumerations = self.enumerations();
        if !enumerations.is_empty() {
            let _ = writeln!(w, "  <TypeDefinitions>");
            for e in enumerations {
                let _ = writeln!(
                    w,
                    r#"    <SimpleType name="{}" description="{}">"#,
                    escape(e.name),
                    escape(e.description)
                );
                let _ = writeln!(w, "      <Enumeration>");
                for (name, value, d) in &e.items {
                    let _ = writeln!(
                        w,
                        r#"        <Item name="{}" value="{value}" description="{}"/>"#,
                        escape(name),
                        escape(d)
                    );
                }
                let _ = writeln!(w, "      </Enumeration>");
                let _ = writeln!(w, "    </SimpleType>");
            }
            let _ = writeln!(w, "  </TypeDefinitions>");
        }
        let _ = writeln!(w, "  <LogCategories>");
        for (name, d) in self.log_categories {
            let _ = writeln!(
                w,
                r#"    <Category name="{name}" description="{}"/>"#,
                escape(d)
            );
        }
        let _ = writeln!(w, "  </LogCategories>");
        let (t0, t1, h) = self.default_experiment;
        let _ = writeln!(
            w,
            r#"  <DefaultExperiment startTime="{}" stopTime="{}" stepSize="{}"/>"#,
            real(t0),
            real(t1),
            real(h)
        );
        let _ = writeln!(w, "  <ModelVariables>");
        let mut outputs = Vec::new();
        for (i, v) in self.variables.iter().enumerate() {
            let causality = match v.causality {
                Causality::Parameter => "parameter",
                Causality::Input => "input",
                Causality::Output => "output",
            };
            let variability = match v.variability {
                Variability::Fixed => "fixed",
                Variability::Tunable => "tunable",
                Variability::Continuous => "continuous",
                Variability::Discrete => "discrete",
            };
            let initial = if v.causality == Causality::Output {
                outputs.push(i + 1);
                r#" initial="calculated""#
            } else {
                ""
            };
            let _ = writeln!(
                w,
                r#"    <ScalarVariable name="{}" valueReference="{}" causality="{causality}" variability="{variability}"{initial} description="{}">"#,
                escape(&v.name),
                v.vr,
                escape(&v.description)
            );
            let start = match v.start {
                Start::Real(Some(s)) => format!(r#" start="{}""#, real(s)),
                Start::Integer(Some(s)) => format!(r#" start="{s}""#),
                Start::Boolean(Some(s)) => format!(r#" start="{}""#, b(s)),
                _ => String::new(),
            };
            let unit = if v.unit.is_empty() {
                String::new()
            } else {
                format!(r#" unit="{}""#, escape(v.unit))
            };
            let range = range_attributes(v);
            match &v.enumeration {
                Some(e) => {
                    let _ = writeln!(
                        w,
                        r#"      <Enumeration declaredType="{}"{range}{start}/>"#,
                        escape(e.name)
                    );
                }
                None => {
                    let _ = writeln!(w, "      <{}{unit}{range}{start}/>", v.start.type_name());
                }
            }
            let _ = writeln!(w, "    </ScalarVariable>");
        }
        let _ = writeln!(w, "  </ModelVariables>");
        let _ = writeln!(w, "  <ModelStructure>");
        let _ = writeln!(w, "    <Outputs>");
        for i in &outputs {
            let _ = writeln!(w, r#"      <Unknown index="{i}" dependencies=""/>"#);
        }
        let _ = writeln!(w, "    </Outputs>");
        let _ = writeln!(w, "    <InitialUnknowns>");
        for i in &outputs {
            let deps = self
                .initial_dependencies(&self.variables[i - 1])
                .iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(" ");
            let _ = writeln!(w, r#"      <Unknown index="{i}" dependencies="{deps}"/>"#);
        }
        let _ = writeln!(w, "    </InitialUnknowns>");
        let _ = writeln!(w, "  </ModelStructure>");
        let _ = writeln!(w, "</fmiModelDescription>");
        x
    }

    /// The distinct enumeration types of the variables, in order of first use. Panics if two
    /// variables declare different types of one name (a table error the description test catches).
    pub fn enumerations(&self) -> Vec<&Enumeration> {
        let mut out: Vec<&Enumeration> = Vec::new();
        for e in self.variables.iter().filter_map(|v| v.enumeration.as_ref()) {
            match out.iter().find(|o| o.name == e.name) {
                Some(o) => assert_eq!(*o, e, "two definitions of enumeration {}", e.name),
                None => out.push(e),
            }
        }
        out
    }

    /// The 1-based indices, ascending, of the knowns (inputs and parameters) that `output`
    /// depends on in Initialization Mode. Panics on a name that is not a known of this model (a
    /// table error the description test catches).
    pub fn initial_dependencies(&self, output: &Variable) -> Vec<usize> {
        let known = |v: &Variable| matches!(v.causality, Causality::Input | Causality::Parameter);
        let mut indices: Vec<usize> = match &output.initial_dependencies {
            InitialDependencies::AllKnowns => (1..=self.variables.len())
                .filter(|&i| known(&self.variables[i - 1]))
                .collect(),
            InitialDependencies::Only(names) => names
                .iter()
                .map(|n| {
                    let i = self
                        .variables
                        .iter()
                        .position(|v| &v.name == n && known(v))
                        .unwrap_or_else(|| {
                            panic!("{}: {n} is not an input or parameter", output.name)
                        });
                    i + 1
                })
                .collect(),
        };
        indices.sort_unstable();
        indices.dedup();
        indices
    }

    /// What a tool would trip over: a Real without a unit, a start outside its declared range or
    /// not an item of its enumeration, an enumeration on a non-Integer, a range with min > max.
    pub fn problems(&self) -> Vec<String> {
        let mut p = Vec::new();
        for v in &self.variables {
            let start = match v.start {
                Start::Real(s) => s,
                Start::Integer(s) => s.map(f64::from),
                Start::Boolean(_) => None,
            };
            if matches!(v.start, Start::Real(_)) && v.unit.is_empty() {
                p.push(format!("{}: a Real without a unit", v.name));
            }
            if !v.unit.is_empty() && !UNITS.iter().any(|u| u.name == v.unit) {
                p.push(format!("{}: unit {:?} is not defined", v.name, v.unit));
            }
            if let (Some(min), Some(max)) = (v.min, v.max)
                && min > max
            {
                p.push(format!("{}: min {min} > max {max}", v.name));
            }
            if let Some(s) = start
                && (v.min.is_some_and(|m| s < m) || v.max.is_some_and(|m| s > m))
            {
                p.push(format!(
                    "{}: start {s} outside [{:?}, {:?}]",
                    v.name, v.min, v.max
                ));
            }
            if let Some(e) = &v.enumeration {
                match v.start {
                    Start::Integer(s) => {
                        if s.is_some_and(|s| !e.items.iter().any(|i| i.1 == s)) {
                            p.push(format!("{}: start is not an item of {}", v.name, e.name));
                        }
                    }
                    _ => p.push(format!("{}: an enumeration must be an Integer", v.name)),
                }
            }
        }
        p
    }

    /// The variable named `name`.
    pub fn variable(&self, name: &str) -> Option<&Variable> {
        self.variables.iter().find(|v| v.name == name)
    }

    /// Compare `committed` (the text of `modelDescription/<id>.xml`) with [`ModelInfo::to_xml`]. With
    /// the environment variable `UPDATE_MODEL_DESCRIPTION=1` the file at `path` is rewritten instead.
    pub fn check_committed(&self, path: &std::path::Path) -> Result<(), String> {
        let generated = self.to_xml();
        if std::env::var("UPDATE_MODEL_DESCRIPTION").as_deref() == Ok("1") {
            return std::fs::write(path, &generated)
                .map_err(|e| format!("{}: {e}", path.display()));
        }
        let committed =
            std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        if committed == generated {
            return Ok(());
        }
        let line = committed
            .lines()
            .zip(generated.lines())
            .position(|(a, b)| a != b)
            .unwrap_or_else(|| committed.lines().count().min(generated.lines().count()));
        Err(format!(
            "{} differs from the binary's variable table at line {}:\n  file:   {}\n  binary: {}\n\
             (regenerate with UPDATE_MODEL_DESCRIPTION=1 cargo test)",
            path.display(),
            line + 1,
            committed.lines().nth(line).unwrap_or("<end of file>"),
            generated.lines().nth(line).unwrap_or("<end of file>")
        ))
    }
}
