//! modelDescription.xml as the importer needs it: identity (fmiVersion, GUID, modelIdentifier of
//! the Co-Simulation interface), capability flags, the default experiment and the scalar variables
//! with name, value reference, type, causality, variability and start value.
#![forbid(unsafe_code)]

use std::collections::HashMap;
use std::fmt;

use crate::error::FmiError;

/// The type element of a ScalarVariable. Enumerations are read and written as Integer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VarType {
    Real,
    Integer,
    Boolean,
    String,
    Enumeration,
}

impl fmt::Display for VarType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            VarType::Real => "Real",
            VarType::Integer => "Integer",
            VarType::Boolean => "Boolean",
            VarType::String => "String",
            VarType::Enumeration => "Enumeration",
        })
    }
}

/// `causality` (default `local`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Causality {
    Parameter,
    CalculatedParameter,
    Input,
    Output,
    Local,
    Independent,
}

/// `variability` (default `continuous`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variability {
    Constant,
    Fixed,
    Tunable,
    Discrete,
    Continuous,
}

/// A typed value of a variable.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    Real(f64),
    Integer(i32),
    Boolean(bool),
    String(String),
}

impl Value {
    /// The value as f64 (Boolean as 0/1), for CSV columns and comparisons; `None` for strings.
    pub fn as_f64(&self) -> Option<f64> {
        match self {
            Value::Real(v) => Some(*v),
            Value::Integer(v) => Some(f64::from(*v)),
            Value::Boolean(v) => Some(if *v { 1.0 } else { 0.0 }),
            Value::String(_) => None,
        }
    }
}

impl fmt::Display for Value {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Value::Real(v) => write!(f, "{v}"),
            Value::Integer(v) => write!(f, "{v}"),
            Value::Boolean(v) => write!(f, "{v}"),
            Value::String(v) => write!(f, "{v:?}"),
        }
    }
}

/// One ScalarVariable.
#[derive(Debug, Clone, PartialEq)]
pub struct Variable {
    pub name: String,
    pub value_reference: u32,
    pub var_type: VarType,
    pub causality: Causality,
    pub variability: Variability,
    /// The `start` attribute, parsed to the variable's type.
    pub start: Option<Value>,
    pub unit: Option<String>,
    pub description: Option<String>,
}

/// `<DefaultExperiment>`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DefaultExperiment {
    pub start_time: Option<f64>,
    pub stop_time: Option<f64>,
    pub tolerance: Option<f64>,
    pub step_size: Option<f64>,
}

/// The parts of modelDescription.xml a Co-Simulation importer uses.
#[derive(Debug, Clone)]
pub struct ModelDescription {
    pub fmi_version: String,
    pub model_name: String,
    pub guid: String,
    /// `CoSimulation/@modelIdentifier`: the library is `binaries/<platform>/<id>.so`.
    pub model_identifier: String,
    pub can_handle_variable_communication_step_size: bool,
    pub can_get_and_set_fmu_state: bool,
    pub can_serialize_fmu_state: bool,
    pub default_experiment: Option<DefaultExperiment>,
    pub log_categories: Vec<String>,
    pub variables: Vec<Variable>,
    by_name: HashMap<String, usize>,
}

fn bad(message: String) -> FmiError {
    FmiError::Description { message }
}

fn flag(node: roxmltree::Node<'_, '_>, name: &str) -> Result<bool, FmiError> {
    match node.attribute(name) {
        None | Some("false") => Ok(false),
        Some("true") => Ok(true),
        Some(other) => Err(bad(format!(
            "CoSimulation/@{name} must be true or false, was {other:?}"
        ))),
    }
}

fn real_attr(node: roxmltree::Node<'_, '_>, name: &str) -> Result<Option<f64>, FmiError> {
    node.attribute(name)
        .map(|v| {
            v.trim().parse::<f64>().map_err(|_| {
                bad(format!(
                    "{}/@{name} must be a real number, was {v:?}",
                    node.tag_name().name()
                ))
            })
        })
        .transpose()
}

fn parse_start(var: &str, ty: VarType, text: &str) -> Result<Value, FmiError> {
    let fail = || bad(format!("start of {var} ({ty}) is not valid: {text:?}"));
    Ok(match ty {
        VarType::Real => Value::Real(text.trim().parse().map_err(|_| fail())?),
        VarType::Integer | VarType::Enumeration => {
            Value::Integer(text.trim().parse().map_err(|_| fail())?)
        }
        VarType::Boolean => match text.trim() {
            "true" | "1" => Value::Boolean(true),
            "false" | "0" => Value::Boolean(false),
            _ => return Err(fail()),
        },
        VarType::String => Value::String(text.to_owned()),
    })
}

fn parse_variable(sv: roxmltree::Node<'_, '_>) -> Result<Variable, FmiError> {
    let name = sv
        .attribute("name")
        .ok_or_else(|| bad("a ScalarVariable has no name".into()))?
        .to_owned();
    let vr_text = sv
        .attribute("valueReference")
        .ok_or_else(|| bad(format!("{name} has no valueReference")))?;
    let value_reference = vr_text.trim().parse::<u32>().map_err(|_| {
        bad(format!(
            "valueReference of {name} must be u32, was {vr_text:?}"
        ))
    })?;
    let causality = match sv.attribute("causality").unwrap_or("local") {
        "parameter" => Causality::Parameter,
        "calculatedParameter" => Causality::CalculatedParameter,
        "input" => Causality::Input,
        "output" => Causality::Output,
        "local" => Causality::Local,
        "independent" => Causality::Independent,
        other => return Err(bad(format!("causality of {name} is unknown: {other:?}"))),
    };
    let variability = match sv.attribute("variability").unwrap_or("continuous") {
        "constant" => Variability::Constant,
        "fixed" => Variability::Fixed,
        "tunable" => Variability::Tunable,
        "discrete" => Variability::Discrete,
        "continuous" => Variability::Continuous,
        other => return Err(bad(format!("variability of {name} is unknown: {other:?}"))),
    };
    let type_node = sv
        .children()
        .find(|c| c.is_element() && c.tag_name().name() != "Annotations")
        .ok_or_else(|| bad(format!("{name} has no type element")))?;
    let var_type = match type_node.tag_name().name() {
        "Real" => VarType::Real,
        "Integer" => VarType::Integer,
        "Boolean" => VarType::Boolean,
        "String" => VarType::String,
        "Enumeration" => VarType::Enumeration,
        other => return Err(bad(format!("type element of {name} is unknown: {other:?}"))),
    };
    let start = type_node
        .attribute("start")
        .map(|s| parse_start(&name, var_type, s))
        .transpose()?;
    Ok(Variable {
        value_reference,
        var_type,
        causality,
        variability,
        start,
        unit: type_node.attribute("unit").map(str::to_owned),
        description: sv.attribute("description").map(str::to_owned),
        name,
    })
}

impl ModelDescription {
    /// Parse the text of modelDescription.xml. Refuses anything but FMI 2.0 with a Co-Simulation
    /// interface, duplicate variable names, and malformed attributes, naming the offender.
    pub fn parse(xml: &str) -> Result<ModelDescription, FmiError> {
        let doc = roxmltree::Document::parse(xml).map_err(|e| bad(format!("not XML: {e}")))?;
        let root = doc.root_element();
        if root.tag_name().name() != "fmiModelDescription" {
            return Err(bad(format!(
                "root element must be fmiModelDescription, was {}",
                root.tag_name().name()
            )));
        }
        let attr = |n: &str| {
            root.attribute(n)
                .map(str::to_owned)
                .ok_or_else(|| bad(format!("fmiModelDescription has no {n}")))
        };
        let fmi_version = attr("fmiVersion")?;
        if fmi_version != "2.0" {
            return Err(bad(format!("fmiVersion must be 2.0, was {fmi_version:?}")));
        }
        let model_name = attr("modelName")?;
        let guid = attr("guid")?;
        let element = |n: &str| {
            root.children()
                .find(|c| c.is_element() && c.tag_name().name() == n)
        };
        let cs = element("CoSimulation")
            .ok_or_else(|| bad("no CoSimulation element: not a Co-Simulation FMU".into()))?;
        let model_identifier = cs
            .attribute("modelIdentifier")
            .ok_or_else(|| bad("CoSimulation has no modelIdentifier".into()))?
            .to_owned();
        let default_experiment = element("DefaultExperiment")
            .map(|d| -> Result<DefaultExperiment, FmiError> {
                Ok(DefaultExperiment {
                    start_time: real_attr(d, "startTime")?,
                    stop_time: real_attr(d, "stopTime")?,
                    tolerance: real_attr(d, "tolerance")?,
                    step_size: real_attr(d, "stepSize")?,
                })
            })
            .transpose()?;
        let log_categories = element("LogCategories")
            .map(|lc| {
                lc.children()
                    .filter(|c| c.has_tag_name("Category"))
                    .filter_map(|c| c.attribute("name").map(str::to_owned))
                    .collect()
            })
            .unwrap_or_default();
        let mut variables = Vec::new();
        if let Some(mv) = element("ModelVariables") {
            for sv in mv.children().filter(|c| c.has_tag_name("ScalarVariable")) {
                variables.push(parse_variable(sv)?);
            }
        }
        let mut by_name = HashMap::with_capacity(variables.len());
        for (i, v) in variables.iter().enumerate() {
            if by_name.insert(v.name.clone(), i).is_some() {
                return Err(bad(format!("variable name {:?} appears twice", v.name)));
            }
        }
        Ok(ModelDescription {
            can_handle_variable_communication_step_size: flag(
                cs,
                "canHandleVariableCommunicationStepSize",
            )?,
            can_get_and_set_fmu_state: flag(cs, "canGetAndSetFMUstate")?,
            can_serialize_fmu_state: flag(cs, "canSerializeFMUstate")?,
            fmi_version,
            model_name,
            guid,
            model_identifier,
            default_experiment,
            log_categories,
            variables,
            by_name,
        })
    }

    /// The variable called `name`, or `FmiError::UnknownVariable` naming the model.
    pub fn variable(&self, name: &str) -> Result<&Variable, FmiError> {
        self.by_name
            .get(name)
            .map(|&i| &self.variables[i])
            .ok_or_else(|| FmiError::UnknownVariable {
                model: self.model_name.clone(),
                name: name.to_owned(),
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const XML: &str = r#"<?xml version="1.0"?>
<fmiModelDescription fmiVersion="2.0" modelName="m" guid="{g}">
  <CoSimulation modelIdentifier="m_id" canGetAndSetFMUstate="true"/>
  <LogCategories><Category name="logAll"/></LogCategories>
  <DefaultExperiment startTime="0" stopTime="30.0" stepSize="0.1"/>
  <ModelVariables>
    <ScalarVariable name="x" valueReference="3" causality="output"><Real/></ScalarVariable>
    <ScalarVariable name="n" valueReference="4" causality="parameter" variability="fixed">
      <Integer start="20"/></ScalarVariable>
    <ScalarVariable name="b" valueReference="5" causality="parameter" variability="fixed">
      <Boolean start="true"/></ScalarVariable>
  </ModelVariables>
</fmiModelDescription>"#;

    #[test]
    fn parses_identity_variables_and_defaults() {
        let md = ModelDescription::parse(XML).unwrap();
        assert_eq!(md.model_identifier, "m_id");
        assert_eq!(md.guid, "{g}");
        assert!(md.can_get_and_set_fmu_state);
        assert!(!md.can_serialize_fmu_state);
        assert_eq!(md.default_experiment.unwrap().step_size, Some(0.1));
        assert_eq!(md.log_categories, vec!["logAll".to_owned()]);
        let x = md.variable("x").unwrap();
        assert_eq!(
            (x.value_reference, x.var_type, x.causality, x.variability),
            (3, VarType::Real, Causality::Output, Variability::Continuous)
        );
        assert_eq!(md.variable("n").unwrap().start, Some(Value::Integer(20)));
        assert_eq!(md.variable("b").unwrap().start, Some(Value::Boolean(true)));
        let err = md.variable("y").unwrap_err().to_string();
        assert_eq!(err, "m has no variable \"y\"");
    }

    #[test]
    fn reads_an_enumeration_as_an_integer_valued_variable() {
        let xml = XML
            .replace(
                "<CoSimulation",
                r#"<TypeDefinitions><SimpleType name="Mode"><Enumeration>
                     <Item name="SQP" value="0"/><Item name="RTI" value="1"/>
                   </Enumeration></SimpleType></TypeDefinitions>
                   <CoSimulation"#,
            )
            .replace(
                r#"<Integer start="20"/>"#,
                r#"<Enumeration declaredType="Mode" start="1"/>"#,
            );
        let md = ModelDescription::parse(&xml).unwrap();
        let n = md.variable("n").unwrap();
        assert_eq!(n.var_type, VarType::Enumeration);
        assert_eq!(n.start, Some(Value::Integer(1)));
    }

    #[test]
    fn refuses_wrong_version_missing_cs_and_bad_numbers() {
        let v1 = XML.replace("fmiVersion=\"2.0\"", "fmiVersion=\"1.0\"");
        assert!(
            ModelDescription::parse(&v1)
                .unwrap_err()
                .to_string()
                .contains("fmiVersion must be 2.0, was \"1.0\"")
        );
        let me = XML.replace("CoSimulation", "ModelExchange");
        assert!(
            ModelDescription::parse(&me)
                .unwrap_err()
                .to_string()
                .contains("no CoSimulation element")
        );
        let vr = XML.replace("valueReference=\"3\"", "valueReference=\"-3\"");
        assert!(
            ModelDescription::parse(&vr)
                .unwrap_err()
                .to_string()
                .contains("valueReference of x must be u32, was \"-3\"")
        );
        let dup = XML.replace("name=\"n\"", "name=\"x\"");
        assert!(
            ModelDescription::parse(&dup)
                .unwrap_err()
                .to_string()
                .contains("\"x\" appears twice")
        );
    }
}
