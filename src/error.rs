//! The one error type of the controller: bad settings, bad measurements, refused changes and bad
//! snapshots. Messages name the FMU variable and the value ("horizon must be >= 1, was 0").

use std::fmt;

/// Why the controller refused a call. A solve that stops short is never an error: it is a
/// [`crate::SolveStatus`] inside `Ok`.
#[derive(Debug, Clone, PartialEq)]
pub enum NmpcError {
    /// A setting is out of range. `field` is the FMU variable name (`horizon`, `q1`, `obstacle2_r`).
    Setting {
        field: String,
        requirement: String,
        value: f64,
    },
    /// A measured (or in-flight) value is not finite. `component` is the FMU variable name.
    Measurement { component: &'static str, value: f64 },
    /// A change of a setting that fixes the problem structure was asked for after construction.
    Structural {
        field: &'static str,
        current: String,
        requested: String,
    },
    /// A snapshot does not belong to this controller or is damaged.
    Snapshot(String),
    /// The QP solver could not be set up (should not happen with validated settings).
    Setup(String),
}

/// A value as people write it: `0`, `-0.4`, `NaN`, `inf`, but `1e300` rather than 301 digits.
pub(crate) struct Value(pub f64);

impl fmt::Display for Value {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let v = self.0;
        if v.is_finite() && v != 0.0 && !(1e-4..1e15).contains(&v.abs()) {
            write!(f, "{v:e}")
        } else {
            write!(f, "{v}")
        }
    }
}

impl fmt::Display for NmpcError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            NmpcError::Setting {
                field,
                requirement,
                value,
            } => write!(f, "{field} must be {requirement}, was {}", Value(*value)),
            NmpcError::Measurement { component, value } => {
                write!(f, "{component} must be finite, was {}", Value(*value))
            }
            NmpcError::Structural {
                field,
                current,
                requested,
            } => write!(
                f,
                "{field} is fixed at construction ({current}) and cannot change to {requested}"
            ),
            NmpcError::Snapshot(why) => write!(f, "snapshot rejected: {why}"),
            NmpcError::Setup(why) => write!(f, "QP solver setup failed: {why}"),
        }
    }
}

impl std::error::Error for NmpcError {}

impl From<arm_model::ObstacleError> for NmpcError {
    fn from(e: arm_model::ObstacleError) -> NmpcError {
        NmpcError::Setting {
            field: e.field.to_string(),
            requirement: e.requirement,
            value: e.value,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_name_the_variable_and_value() {
        let e = NmpcError::Setting {
            field: "horizon".into(),
            requirement: ">= 1".into(),
            value: 0.0,
        };
        assert_eq!(e.to_string(), "horizon must be >= 1, was 0");
        let e = NmpcError::Measurement {
            component: "theta1",
            value: f64::NAN,
        };
        assert_eq!(e.to_string(), "theta1 must be finite, was NaN");
    }
}
