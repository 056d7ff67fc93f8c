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

/// Largest magnitude a gain may have \[chosen\]: far beyond any gain that flies (the auto-pilot's
/// are ≤ 150, the formation law's ≤ 2) yet small enough that products of gains and states stay
/// finite; a gain inside it that makes the physics diverge is a legitimate `diverged` run.
pub const MAX_GAIN: f64 = 1.0e6;

/// A number as a domain bound is written in a message: `1e6`, not `1000000`.
fn bound(x: f64) -> String {
    if x != 0.0 && (x.abs() >= 1.0e5 || x.abs() < 1.0e-3) {
        format!("{x:e}")
    } else {
        x.to_string()
    }
}

/// The domain checks every section shares, collecting [`ConfigIssue`]s with keys relative to the
/// section. Each check is written so that NaN fails it (`!(lo <= x && x <= hi)`), and each
/// bound is finite, so ±inf fails too.
#[derive(Debug, Default)]
pub struct Checks {
    issues: Vec<ConfigIssue>,
}

impl Checks {
    /// No issues yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// The issues found, in the order of the checks.
    pub fn finish(self) -> Vec<ConfigIssue> {
        self.issues
    }

    /// Adds an issue found by a check of its own.
    pub fn push(&mut self, issue: ConfigIssue) {
        self.issues.push(issue);
    }

    /// Adds issues of a subsection, placed under `prefix`.
    pub fn extend_under(&mut self, prefix: &str, issues: Vec<ConfigIssue>) {
        self.issues
            .extend(issues.into_iter().map(|i| i.under(prefix)));
    }

    /// `0 < x ≤ hi`: `what` names the quantity (`"a mass in kg"`).
    pub fn positive(&mut self, key: &str, x: f64, hi: f64, what: &str) {
        if !(x > 0.0 && x <= hi) {
            self.issues.push(ConfigIssue::new(
                key,
                format!("{what} > 0 and ≤ {}", bound(hi)),
                x.to_string(),
            ));
        }
    }

    /// `lo ≤ x ≤ hi`.
    pub fn within(&mut self, key: &str, x: f64, lo: f64, hi: f64, what: &str) {
        if !(lo <= x && x <= hi) {
            self.issues.push(ConfigIssue::new(
                key,
                format!("{what} in {}..={}", bound(lo), bound(hi)),
                x.to_string(),
            ));
        }
    }

    /// A gain: `0 ≤ x ≤` [`MAX_GAIN`] (0 switches its term off).
    pub fn gain(&mut self, key: &str, x: f64) {
        self.within(
            key,
            x,
            0.0,
            MAX_GAIN,
            "a gain ≥ 0 (0 switches the term off)",
        );
    }

    /// Every element of `xs` `0 < x ≤ hi` (one issue naming the array).
    pub fn all_positive(&mut self, key: &str, xs: &[f64], hi: f64, what: &str) {
        if !xs.iter().all(|&x| x > 0.0 && x <= hi) {
            self.issues.push(ConfigIssue::new(
                key,
                format!("{what}, each > 0 and ≤ {}", bound(hi)),
                format!("{xs:?}"),
            ));
        }
    }

    /// Every element of `xs` `lo ≤ x ≤ hi` (one issue naming the array).
    pub fn all_within(&mut self, key: &str, xs: &[f64], lo: f64, hi: f64, what: &str) {
        if !xs.iter().all(|&x| lo <= x && x <= hi) {
            self.issues.push(ConfigIssue::new(
                key,
                format!("{what}, each in {}..={}", bound(lo), bound(hi)),
                format!("{xs:?}"),
            ));
        }
    }

    /// Every element of `xs` a gain (see [`gain`](Self::gain)).
    pub fn all_gains(&mut self, key: &str, xs: &[f64]) {
        self.all_within(key, xs, 0.0, MAX_GAIN, "gains ≥ 0");
    }

    /// An optional value: checked as [`within`](Self::within) when set.
    pub fn within_opt(&mut self, key: &str, x: Option<f64>, lo: f64, hi: f64, what: &str) {
        if let Some(x) = x {
            self.within(key, x, lo, hi, &format!("{what} (or leave it out)"));
        }
    }

    /// An integer `lo ≤ n ≤ hi`.
    pub fn int_within(&mut self, key: &str, n: u64, lo: u64, hi: u64, what: &str) {
        if !(lo..=hi).contains(&n) {
            self.issues.push(ConfigIssue::new(
                key,
                format!("{what} in {lo}..={hi}"),
                n.to_string(),
            ));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_check_fails_nan_and_infinities() {
        for x in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let mut c = Checks::new();
            c.positive("a", x, 10.0, "a time");
            c.within("b", x, -1.0, 1.0, "a value");
            c.gain("c", x);
            c.all_positive("d", &[1.0, x], 10.0, "times");
            c.all_within("e", &[x], 0.0, 1.0, "fractions");
            c.within_opt("f", Some(x), 0.0, 1.0, "a time");
            let keys: Vec<String> = c.finish().into_iter().map(|i| i.key).collect();
            assert_eq!(keys, ["a", "b", "c", "d", "e", "f"], "{x}");
        }
        let mut c = Checks::new();
        c.positive("a", 0.0, 10.0, "a time");
        c.positive("b", 10.0, 10.0, "a time");
        c.within("c", 1.0, -1.0, 1.0, "a value");
        c.within_opt("d", None, 0.0, 1.0, "a time");
        c.int_within("e", 0, 1, 3, "a count");
        let i = c.finish();
        assert_eq!(i.len(), 2);
        assert_eq!((i[0].key.as_str(), i[1].key.as_str()), ("a", "e"));
        assert_eq!(i[0].expected, "a time > 0 and ≤ 10");
    }
}
