//! The FMI 2.0 Co-Simulation binding of the controller: the variable table and the `Model` that runs
//! the NMPC in `fmi2DoStep`.

pub mod variables;
