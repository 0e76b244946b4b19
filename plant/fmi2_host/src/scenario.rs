//! Scenarios of scripts/scenarios.toml (placeholder until the file lands).
#![forbid(unsafe_code)]
