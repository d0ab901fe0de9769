//! Configuration errors: each names the file, the key path, the value and the rule.

use std::fmt;

/// One problem found in a configuration.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Problem {
    /// The key path, e.g. `cadence.h_e` (empty for a problem with the whole file).
    pub key: String,
    /// The offending value as written, when there is one.
    pub value: Option<String>,
    /// The rule that was broken and what to do about it.
    pub message: String,
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (&self.key[..], &self.value) {
            ("", _) => write!(f, "{}", self.message),
            (key, Some(value)) => write!(f, "{key} = {value}: {}", self.message),
            (key, None) => write!(f, "{key}: {}", self.message),
        }
    }
}

/// Every problem of one configuration file (never just the first), so a user fixes them in one go.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub struct ConfigErrors {
    /// Where the configuration came from (a path, or `<embedded default>`).
    pub origin: String,
    /// The problems, in the order they were found.
    pub problems: Vec<Problem>,
}

impl ConfigErrors {
    /// Whether a problem concerns `key`.
    pub fn mentions(&self, key: &str) -> bool {
        self.problems
            .iter()
            .any(|p| p.key == key || p.message.contains(key))
    }
}

impl fmt::Display for ConfigErrors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let n = self.problems.len();
        write!(
            f,
            "{}: {n} configuration error{}",
            self.origin,
            if n == 1 { "" } else { "s" }
        )?;
        for p in &self.problems {
            write!(f, "\n  {}: {p}", self.origin)?;
        }
        Ok(())
    }
}
