//! Physical parameters of the arm, their validation, and the mapping between the two angle
//! conventions (states and generalised forces).

use crate::{Input, State};

/// The ranges of the arm and obstacle parameters that both FMUs accept and declare as `min`/`max`:
/// beyond them products such as `L^2 M omega^2` overflow or the mass matrix becomes singular in
/// floating point; generous for any real arm.
pub mod limits {
    /// L1, L2 \[m\]
    pub const LENGTH: (f64, f64) = (1e-3, 1e3);
    /// obstacle centre coordinates \[m\]
    pub const COORDINATE: (f64, f64) = (-LENGTH.1, LENGTH.1);
    /// obstacle radius \[m\] (> 0 for an active obstacle)
    pub const RADIUS: (f64, f64) = (0.0, LENGTH.1);
    /// an obstacle's x, y and r, in the order of its FMU parameters
    pub const OBSTACLE: [(f64, f64); 3] = [COORDINATE, COORDINATE, RADIUS];
    /// M1, M2 \[kg\]
    pub const MASS: (f64, f64) = (1e-3, 1e6);
    /// g \[m/s^2\]
    pub const GRAVITY: (f64, f64) = (0.0, 1e3);
    /// damping1, damping2 \[N m s/rad\]
    pub const DAMPING: (f64, f64) = (0.0, 1e6);
}

/// Which angle convention `theta2` and `u` use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Convention {
    /// Paper: theta2 is the absolute angle of link 2; u are generalised forces of (theta1, theta2).
    #[default]
    Absolute,
    /// Joint: theta2 is the elbow angle relative to link 1; u are joint motor torques.
    Relative,
}

impl Convention {
    /// What the FMUs' `Convention` type says of the convention.
    pub const DESCRIPTION: &str = "angle convention of theta2 and u";
    /// Each convention with its name and meaning, in index order (the FMUs' `Convention` items).
    pub const ITEMS: [(Convention, &str, &str); 2] = [
        (
            Convention::Absolute,
            "absolute",
            "theta2 is the absolute angle of link 2, u the generalised forces (paper)",
        ),
        (
            Convention::Relative,
            "relative",
            "theta2 is the elbow angle, u the joint torques",
        ),
    ];

    /// 0 = absolute, 1 = relative (the FMU integer encoding).
    pub fn from_index(i: i32) -> Option<Convention> {
        match i {
            0 => Some(Convention::Absolute),
            1 => Some(Convention::Relative),
            _ => None,
        }
    }
    /// The FMU integer encoding, inverse of [`Convention::from_index`].
    pub fn index(self) -> i32 {
        match self {
            Convention::Absolute => 0,
            Convention::Relative => 1,
        }
    }
}

/// Physical parameters. `Default` is the paper's setup (L = 1 m, M = 1 kg, g = 9.81, no damping).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmParams {
    /// link 1 length \[m\]
    pub l1: f64,
    /// link 2 length \[m\]
    pub l2: f64,
    /// point mass at the end of link 1 (the elbow) \[kg\]
    pub m1: f64,
    /// point mass at the end of link 2 (the tip) \[kg\]
    pub m2: f64,
    /// gravitational acceleration \[m/s^2\]
    pub g: f64,
    /// viscous damping on generalised coordinate 1 [N m s/rad], force `-damping1 * omega1`
    pub damping1: f64,
    /// viscous damping on generalised coordinate 2 [N m s/rad], force `-damping2 * omega2`
    pub damping2: f64,
    /// angle convention of `theta2` and `u`
    pub convention: Convention,
}

/// A parameter that failed validation: which field, which value, why.
///
/// `field` is the FMU variable name (`L1`, `M2`, `g`, `damping1`, ...), so the message can be logged
/// as is.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamError {
    pub field: &'static str,
    pub value: f64,
    pub reason: &'static str,
}
impl std::fmt::Display for ParamError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} {}, was {}", self.field, self.reason, self.value)
    }
}
impl std::error::Error for ParamError {}

impl Default for ArmParams {
    fn default() -> Self {
        ArmParams {
            l1: 1.0,
            l2: 1.0,
            m1: 1.0,
            m2: 1.0,
            g: 9.81,
            damping1: 0.0,
            damping2: 0.0,
            convention: Convention::Absolute,
        }
    }
}

fn positive(field: &'static str, value: f64) -> Result<(), ParamError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(ParamError {
            field,
            value,
            reason: "must be finite and > 0",
        })
    }
}

fn non_negative(field: &'static str, value: f64) -> Result<(), ParamError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(ParamError {
            field,
            value,
            reason: "must be finite and >= 0",
        })
    }
}

impl ArmParams {
    /// Lengths and masses finite and > 0, g and damping finite and >= 0.
    pub fn validate(&self) -> Result<(), ParamError> {
        positive("L1", self.l1)?;
        positive("L2", self.l2)?;
        positive("M1", self.m1)?;
        positive("M2", self.m2)?;
        non_negative("g", self.g)?;
        non_negative("damping1", self.damping1)?;
        non_negative("damping2", self.damping2)?;
        Ok(())
    }

    /// Map a state of this convention to the absolute convention (angles and rates); the identity
    /// when the convention already is absolute.
    pub fn to_absolute(&self, x: &State) -> State {
        match self.convention {
            Convention::Absolute => *x,
            Convention::Relative => State::new(x[0], x[1], x[0] + x[2], x[1] + x[3]),
        }
    }

    /// Map an absolute-convention state to this convention; inverse of [`ArmParams::to_absolute`].
    pub fn from_absolute(&self, x: &State) -> State {
        match self.convention {
            Convention::Absolute => *x,
            Convention::Relative => State::new(x[0], x[1], x[2] - x[0], x[3] - x[1]),
        }
    }

    /// Map generalised forces of the relative convention to the absolute one: (u1 - u2, u2).
    pub fn relative_input_to_absolute(u: &Input) -> Input {
        Input::new(u[0] - u[1], u[1])
    }

    /// Map absolute generalised forces to relative joint torques: (u1 + u2, u2); inverse of
    /// [`ArmParams::relative_input_to_absolute`].
    pub fn absolute_input_to_relative(u: &Input) -> Input {
        Input::new(u[0] + u[1], u[1])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn convention_index_round_trips() {
        for c in [Convention::Absolute, Convention::Relative] {
            assert_eq!(Convention::from_index(c.index()), Some(c));
        }
        assert_eq!(Convention::from_index(0), Some(Convention::Absolute));
        assert_eq!(Convention::from_index(2), None);
        assert_eq!(Convention::from_index(-1), None);
        assert_eq!(Convention::default(), Convention::Absolute);
    }

    #[test]
    fn default_is_paper_setup_and_valid() {
        let p = ArmParams::default();
        assert_eq!((p.l1, p.l2, p.m1, p.m2, p.g), (1.0, 1.0, 1.0, 1.0, 9.81));
        assert_eq!((p.damping1, p.damping2), (0.0, 0.0));
        assert_eq!(p.validate(), Ok(()));
        assert_eq!(ArmParams { g: 0.0, ..p }.validate(), Ok(()));
    }

    #[test]
    fn validate_names_field_and_value() {
        let p = ArmParams::default();
        let e = ArmParams { l2: 0.0, ..p }.validate().unwrap_err();
        assert_eq!((e.field, e.value), ("L2", 0.0));
        assert_eq!(e.to_string(), "L2 must be finite and > 0, was 0");
        assert_eq!(
            ArmParams { m1: -1.0, ..p }.validate().unwrap_err().field,
            "M1"
        );
        assert_eq!(
            ArmParams { m2: f64::NAN, ..p }
                .validate()
                .unwrap_err()
                .field,
            "M2"
        );
        assert_eq!(
            ArmParams {
                l1: f64::INFINITY,
                ..p
            }
            .validate()
            .unwrap_err()
            .field,
            "L1"
        );
        let e = ArmParams { g: -9.81, ..p }.validate().unwrap_err();
        assert_eq!(e.to_string(), "g must be finite and >= 0, was -9.81");
        assert_eq!(
            ArmParams {
                damping1: -0.1,
                ..p
            }
            .validate()
            .unwrap_err()
            .field,
            "damping1"
        );
        assert_eq!(
            ArmParams {
                damping2: f64::NAN,
                ..p
            }
            .validate()
            .unwrap_err()
            .field,
            "damping2"
        );
    }

    #[test]
    fn state_and_input_maps_invert() {
        let rel = ArmParams {
            convention: Convention::Relative,
            ..ArmParams::default()
        };
        let x = State::new(0.3, -1.0, 0.5, 2.0);
        assert_eq!(rel.to_absolute(&x), State::new(0.3, -1.0, 0.8, 1.0));
        assert!((rel.from_absolute(&rel.to_absolute(&x)) - x).norm() < 1e-15);
        let abs = ArmParams::default();
        assert_eq!(abs.to_absolute(&x), x);
        assert_eq!(abs.from_absolute(&x), x);
        let u = Input::new(3.0, 1.0);
        assert_eq!(
            ArmParams::relative_input_to_absolute(&u),
            Input::new(2.0, 1.0)
        );
        assert_eq!(
            ArmParams::absolute_input_to_relative(&Input::new(2.0, 1.0)),
            u
        );
    }
}
