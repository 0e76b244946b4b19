//! `VecLog`: a `Log` that records every line in memory, for unit tests of a `Model` without an
//! importer.
#![forbid(unsafe_code)]

use crate::{Log, LogStatus};

/// One recorded log line.
#[derive(Debug, Clone, PartialEq)]
pub struct LogLine {
    pub status: LogStatus,
    pub category: &'static str,
    pub message: String,
}

/// Records every line (all categories count as enabled).
#[derive(Debug, Clone, Default)]
pub struct VecLog {
    pub lines: Vec<LogLine>,
}

impl VecLog {
    pub fn new() -> VecLog {
        VecLog::default()
    }

    /// Whether any recorded message contains `needle`.
    pub fn contains(&self, needle: &str) -> bool {
        self.lines.iter().any(|l| l.message.contains(needle))
    }

    /// Lines with exactly this status.
    pub fn with_status(&self, status: LogStatus) -> impl Iterator<Item = &LogLine> {
        self.lines.iter().filter(move |l| l.status == status)
    }
}

impl Log for VecLog {
    fn log(&mut self, status: LogStatus, category: &'static str, message: &str) {
        self.lines.push(LogLine {
            status,
            category,
            message: message.to_owned(),
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_lines_in_order() {
        let mut log = VecLog::new();
        log.log(LogStatus::Ok, "logEvents", "first");
        log.warning(&crate::Warning {
            category: "logStatusWarning",
            message: "second".into(),
        });
        assert_eq!(log.lines.len(), 2);
        assert!(log.contains("sec"));
        assert_eq!(log.with_status(LogStatus::Warning).count(), 1);
        assert_eq!(log.lines[0].category, "logEvents");
    }
}
