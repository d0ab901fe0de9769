//! Reads one TOML table into typed settings, collecting every problem instead of stopping at the
//! first, and filling defaults for absent keys.
//!
//! serde's derive stops at the first error and cannot suggest a key for a misspelt one; a user
//! fixing a deployment file wants the whole list at once, so sections read themselves through this.

use std::ops::RangeInclusive;

use toml::{Table, Value};

use crate::error::Problem;

/// A string-valued setting with a fixed set of spellings.
pub trait Choice: Sized + Copy + 'static {
    /// Every accepted spelling and its value.
    const CHOICES: &'static [(&'static str, Self)];

    /// The spelling of `self`.
    fn name(self) -> &'static str
    where
        Self: PartialEq,
    {
        Self::CHOICES
            .iter()
            .find(|(_, v)| *v == self)
            .map_or("?", |(n, _)| n)
    }
}

/// A section of the configuration that can read itself. `Default` is "read from an empty table",
/// so every default lives exactly once, next to its key.
pub trait Section: Sized {
    /// Reads the section, reporting problems into `r`.
    fn read(r: &mut Reader<'_>) -> Self;
}

/// Reader over one table at one key path.
pub struct Reader<'a> {
    table: Option<&'a Table>,
    path: String,
    known: Vec<&'static str>,
    problems: &'a mut Vec<Problem>,
}

impl<'a> Reader<'a> {
    /// A reader over `table` (None: the section is absent, every key takes its default).
    pub fn new(table: Option<&'a Table>, path: String, problems: &'a mut Vec<Problem>) -> Self {
        Self {
            table,
            path,
            known: Vec::new(),
            problems,
        }
    }

    /// Full key path of `key` in this section.
    pub fn key_path(&self, key: &str) -> String {
        if self.path.is_empty() {
            key.to_owned()
        } else {
            format!("{}.{key}", self.path)
        }
    }

    /// Records a problem with `key`.
    pub fn problem(&mut self, key: &str, value: Option<&Value>, message: impl Into<String>) {
        let key = self.key_path(key);
        self.problems.push(Problem {
            key,
            value: value.map(render),
            message: message.into(),
        });
    }

    fn get(&mut self, key: &'static str) -> Option<&'a Value> {
        self.known.push(key);
        self.table.and_then(|t| t.get(key))
    }

    /// An unsigned integer in `range`.
    pub fn uint(&mut self, key: &'static str, default: u64, range: RangeInclusive<u64>) -> u64 {
        let Some(v) = self.get(key) else {
            return default;
        };
        match v.as_integer() {
            Some(i) if i >= 0 && range.contains(&(i as u64)) => i as u64,
            Some(_) => {
                let msg = format!("must be an integer in {}..={}", range.start(), range.end());
                self.problem(key, Some(v), msg);
                default
            }
            None => {
                self.problem(
                    key,
                    Some(v),
                    format!("expected an integer, found {}", v.type_str()),
                );
                default
            }
        }
    }

    /// A number (integer or float) in `range`.
    pub fn float(&mut self, key: &'static str, default: f64, range: RangeInclusive<f64>) -> f64 {
        let Some(v) = self.get(key) else {
            return default;
        };
        match number(v) {
            Some(x) if range.contains(&x) => x,
            Some(_) => {
                let msg = format!("must be a number in {}..={}", range.start(), range.end());
                self.problem(key, Some(v), msg);
                default
            }
            None => {
                self.problem(
                    key,
                    Some(v),
                    format!("expected a number, found {}", v.type_str()),
                );
                default
            }
        }
    }

    /// A fixed-length array of numbers, each in `range`.
    pub fn floats<const N: usize>(
        &mut self,
        key: &'static str,
        default: [f64; N],
        range: RangeInclusive<f64>,
    ) -> [f64; N] {
        let Some(v) = self.get(key) else {
            return default;
        };
        let parsed: Option<Vec<f64>> = v.as_array().and_then(|a| a.iter().map(number).collect());
        match parsed {
            Some(xs) if xs.len() == N && xs.iter().all(|x| range.contains(x)) => {
                let mut out = [0.0; N];
                out.copy_from_slice(&xs);
                out
            }
            _ => {
                let msg = format!(
                    "expected an array of {N} numbers, each in {}..={}",
                    range.start(),
                    range.end()
                );
                self.problem(key, Some(v), msg);
                default
            }
        }
    }

    /// A list of unsigned integers, each in `range` (CPU numbers).
    pub fn uints(&mut self, key: &'static str, range: RangeInclusive<u64>) -> Vec<u64> {
        let Some(v) = self.get(key) else {
            return Vec::new();
        };
        let parsed: Option<Vec<u64>> = v.as_array().and_then(|a| {
            a.iter()
                .map(|x| x.as_integer().filter(|&i| i >= 0).map(|i| i as u64))
                .collect()
        });
        match parsed {
            Some(xs) if xs.iter().all(|x| range.contains(x)) => xs,
            _ => {
                let msg = format!(
                    "expected an array of integers in {}..={}",
                    range.start(),
                    range.end()
                );
                self.problem(key, Some(v), msg);
                Vec::new()
            }
        }
    }

    /// A boolean.
    pub fn boolean(&mut self, key: &'static str, default: bool) -> bool {
        let Some(v) = self.get(key) else {
            return default;
        };
        v.as_bool().unwrap_or_else(|| {
            self.problem(
                key,
                Some(v),
                format!("expected true or false, found {}", v.type_str()),
            );
            default
        })
    }

    /// A string; `non_empty` rejects "".
    pub fn string(&mut self, key: &'static str, default: &str, non_empty: bool) -> String {
        let Some(v) = self.get(key) else {
            return default.to_owned();
        };
        match v.as_str() {
            Some("") if non_empty => {
                self.problem(key, Some(v), "must not be empty");
                default.to_owned()
            }
            Some(s) => s.to_owned(),
            None => {
                self.problem(
                    key,
                    Some(v),
                    format!("expected a string, found {}", v.type_str()),
                );
                default.to_owned()
            }
        }
    }

    /// One of `C::CHOICES`.
    pub fn choice<C: Choice>(&mut self, key: &'static str, default: C) -> C {
        let Some(v) = self.get(key) else {
            return default;
        };
        let names = || {
            C::CHOICES
                .iter()
                .map(|(n, _)| format!("\"{n}\""))
                .collect::<Vec<_>>()
        };
        match v.as_str() {
            Some(s) => match C::CHOICES.iter().find(|(n, _)| *n == s) {
                Some((_, c)) => *c,
                None => {
                    let msg = format!("must be one of {}", names().join(", "));
                    self.problem(key, Some(v), msg);
                    default
                }
            },
            None => {
                let msg = format!(
                    "expected one of {}, found {}",
                    names().join(", "),
                    v.type_str()
                );
                self.problem(key, Some(v), msg);
                default
            }
        }
    }

    /// A nested section.
    pub fn section<S: Section>(&mut self, key: &'static str) -> S {
        self.section_with(key, S::read)
    }

    /// A nested section read by `read` (for sections whose defaults depend on where they sit).
    pub fn section_with<S>(
        &mut self,
        key: &'static str,
        read: impl FnOnce(&mut Reader<'_>) -> S,
    ) -> S {
        let path = self.key_path(key);
        let table = match self.get(key) {
            Some(Value::Table(t)) => Some(t),
            Some(v) => {
                self.problem(
                    key,
                    Some(v),
                    format!("expected a table, found {}", v.type_str()),
                );
                None
            }
            None => None,
        };
        let mut sub = Reader::new(table, path, self.problems);
        let s = read(&mut sub);
        sub.finish();
        s
    }

    /// Reports every key of the table that no getter asked for, with the closest known key.
    pub fn finish(self) {
        let Some(table) = self.table else { return };
        for (key, value) in table {
            if self.known.contains(&key.as_str()) {
                continue;
            }
            let best = self
                .known
                .iter()
                .map(|k| (strsim::jaro_winkler(key, k), *k))
                .max_by(|a, b| a.0.total_cmp(&b.0));
            let hint = match best {
                Some((score, k)) if score > 0.75 => {
                    let path = if self.path.is_empty() {
                        k.to_owned()
                    } else {
                        format!("{}.{k}", self.path)
                    };
                    format!("; did you mean '{path}'?")
                }
                _ => format!("; known keys here: {}", self.known.join(", ")),
            };
            let path = if self.path.is_empty() {
                key.clone()
            } else {
                format!("{}.{key}", self.path)
            };
            self.problems.push(Problem {
                key: path,
                value: Some(render(value)),
                message: format!("unknown key{hint}"),
            });
        }
    }
}

fn number(v: &Value) -> Option<f64> {
    v.as_float().or_else(|| v.as_integer().map(|i| i as f64))
}

fn render(v: &Value) -> String {
    let s = v.to_string();
    if s.chars().count() > 60 {
        format!("{}...", s.chars().take(57).collect::<String>())
    } else {
        s
    }
}
