//! The closed loop of the controller and plant FMUs (placeholder until the harness lands).
#![forbid(unsafe_code)]
