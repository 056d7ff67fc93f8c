//! The one error type of configuration checks, shared by every section's `issues()`.
//!
//! It lives below every module that configures something (and below the scenario root that
//! composes them), so that a section's validation can report problems without importing the
//! scenario root. The `experiments` crate maps `key` back to a file, line and column.

/// One problem found in a configuration: the dotted key, what was expected, what was found, and
/// optionally a hint on how to fix it.
#[derive(Clone, Debug, PartialEq)]
pub struct ConfigIssue {
    /// Dotted key, e.g. `sim.physics_hz`.
    pub key: String,
    /// What a valid value looks like.
    pub expected: String,
    /// The offending value, rendered.
    pub found: String,
    /// A hint beyond `expected` (e.g. the related key to change), if there is one.
    pub help: Option<String>,
}

impl ConfigIssue {
    /// An issue without a hint.
    pub fn new(
        key: impl Into<String>,
        expected: impl Into<String>,
        found: impl Into<String>,
    ) -> Self {
        Self {
            key: key.into(),
            expected: expected.into(),
            found: found.into(),
            help: None,
        }
    }

    /// The same issue with a hint.
    pub fn with_help(mut self, help: impl Into<String>) -> Self {
        self.help = Some(help.into());
        self
    }

    /// The same issue with its key placed under `prefix` (a section's own checks report keys
    /// relative to the section; the composing level prefixes them).
    pub fn under(mut self, prefix: &str) -> Self {
        if !prefix.is_empty() {
            self.key = format!("{prefix}.{}", self.key);
        }
        self
    }
}

impl std::fmt::Display for ConfigIssue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "`{}`: expected {}, found {}",
            self.key, self.expected, self.found
        )?;
        if let Some(h) = &self.help {
            write!(f, " ({h})")?;
        }
        Ok(())
    }
}

impl std::error::Error for ConfigIssue {}
