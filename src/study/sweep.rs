//! Sweeps: one study file expanded into many cases — a grid over any keys of the study document
//! times seeded random draws over others — each case a study of its own.
//!
//! ```toml
//! [sweep]
//! grid = { "truth_contact.0.position_m" = [0.5, 1.5] }
//! random = { "truth_contact.0.level_n_m" = { uniform = [0.03, 0.08] }, "noise.seed" = { integers = [1, 99999] } }
//! draws = 4          # random draws per grid point
//! seed = 2026        # the draws of case k depend only on (seed, k): shards draw the same values
//! quick_cases = 2    # the first cases only, with --quick
//! ```
//!
//! Keys are dotted paths into the study document; a number indexes an array of tables
//! (`truth_contact.0` is the first `[[truth_contact]]`). This module only expands and edits
//! documents; the runner runs the cases and collects their tables.

use std::collections::BTreeMap;

use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::record::ColumnData;

/// `[sweep]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepSection {
    /// Key → the values to take (the cases run through every combination, last key fastest).
    #[serde(default)]
    pub grid: BTreeMap<String, Vec<toml::Value>>,
    /// Key → a distribution to draw from at every case.
    #[serde(default)]
    pub random: BTreeMap<String, Draw>,
    /// Random draws per grid point.
    #[serde(default = "default_draws")]
    pub draws: usize,
    /// Seed of the draws.
    #[serde(default)]
    pub seed: u64,
    /// With `--quick`, only the first this many cases.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quick_cases: Option<usize>,
    /// Explicit cases after the grid × draws ones: each sets some of the grid and random keys
    /// (the others take the grid's first value or their draw), e.g. positions next to a rotor.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub extra_cases: Vec<BTreeMap<String, toml::Value>>,
    /// Run the cases in parallel (default), or one after the other with each case's own
    /// stages in parallel: for cases that parallelize inside (the localization), nested
    /// parallelism keeps many cases in flight at once and their wall times mean nothing.
    #[serde(default = "default_parallel_cases")]
    pub parallel_cases: bool,
}

fn default_parallel_cases() -> bool {
    true
}

fn default_draws() -> usize {
    1
}

/// A distribution of a random sweep key.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Draw {
    /// Uniform on [a, b].
    Uniform([f64; 2]),
    /// Uniform integers in [lo, hi].
    Integers([i64; 2]),
}

/// One case of a sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct Case {
    /// 0-based index in the full sweep (the same in every shard).
    pub index: usize,
    /// (key, value) pairs: grid keys then random keys, in key order.
    pub values: Vec<(String, toml::Value)>,
}

/// The largest sweep accepted.
pub const MAX_CASES: usize = 100_000;

impl SweepSection {
    /// Checks the section; the reason names the offending key (relative to `sweep`).
    pub fn validate(&self) -> Result<(), (String, String)> {
        if self.grid.is_empty() && self.random.is_empty() {
            return Err((
                "sweep".into(),
                "name at least one key in `grid` or `random`".into(),
            ));
        }
        for (key, values) in &self.grid {
            if values.is_empty() {
                return Err((
                    format!("sweep.grid.{key}"),
                    "list at least one value".into(),
                ));
            }
            if self.random.contains_key(key) {
                return Err((
                    format!("sweep.random.{key}"),
                    "a key is either on the grid or drawn, not both".into(),
                ));
            }
            for v in values {
                if let Some(x) = v.as_float() {
                    if !x.is_finite() {
                        return Err((format!("sweep.grid.{key}"), "values must be finite".into()));
                    }
                }
            }
        }
        for (key, d) in &self.random {
            let ok = match d {
                Draw::Uniform([a, b]) => a.is_finite() && b.is_finite() && a < b,
                Draw::Integers([lo, hi]) => lo <= hi,
            };
            if !ok {
                return Err((
                    format!("sweep.random.{key}"),
                    "need a finite range with low < high (integers: low <= high)".into(),
                ));
            }
        }
        if self.draws == 0 && self.extra_cases.is_empty() {
            return Err((
                "sweep.draws".into(),
                "must be at least 1 (0 only with extra_cases: then those are the cases)".into(),
            ));
        }
        for (k, case) in self.extra_cases.iter().enumerate() {
            for (key, v) in case {
                if !self.grid.contains_key(key) && !self.random.contains_key(key) {
                    return Err((
                        "sweep.extra_cases".into(),
                        format!("case {k}: `{key}` is neither a grid nor a random key (every case has the same columns)"),
                    ));
                }
                if v.as_float().is_some_and(|x| !x.is_finite()) {
                    return Err((
                        "sweep.extra_cases".into(),
                        format!("case {k}: `{key}` must be finite"),
                    ));
                }
            }
        }
        if self.quick_cases == Some(0) {
            return Err(("sweep.quick_cases".into(), "must be at least 1".into()));
        }
        let grid_points = self
            .grid
            .values()
            .try_fold(1usize, |acc, v| acc.checked_mul(v.len()));
        match grid_points
            .and_then(|g| g.checked_mul(self.draws))
            .and_then(|n| n.checked_add(self.extra_cases.len()))
        {
            Some(n) if n <= MAX_CASES => Ok(()),
            _ => Err((
                "sweep".into(),
                format!("more than {MAX_CASES} cases: split the sweep"),
            )),
        }
    }

    /// Number of cases.
    pub fn n_cases(&self) -> usize {
        self.grid_cases() + self.extra_cases.len()
    }

    fn grid_cases(&self) -> usize {
        self.grid.values().map(Vec::len).product::<usize>() * self.draws
    }

    /// Case `index` (grid point `index / draws`, draw `index % draws`; after those, the
    /// explicit cases).
    pub fn case(&self, index: usize) -> Case {
        let extra = index
            .checked_sub(self.grid_cases())
            .and_then(|k| self.extra_cases.get(k));
        let mut values = match extra {
            Some(e) => grid_point(&self.grid, 0)
                .into_iter()
                .map(|(key, v)| {
                    let v = e.get(&key).cloned().unwrap_or(v);
                    (key, v)
                })
                .collect(),
            None => grid_point(&self.grid, index / self.draws),
        };
        // every case has its own generator: the values do not depend on which cases run
        let mut rng = rand::rngs::StdRng::seed_from_u64(
            self.seed ^ (index as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15),
        );
        for (key, d) in &self.random {
            let v = match d {
                Draw::Uniform([a, b]) => toml::Value::Float(rng.random_range(*a..=*b)),
                Draw::Integers([lo, hi]) => toml::Value::Integer(rng.random_range(*lo..=*hi)),
            };
            let v = extra.and_then(|e| e.get(key)).cloned().unwrap_or(v);
            values.push((key.clone(), v));
        }
        Case { index, values }
    }

    /// Every case.
    pub fn cases(&self) -> Vec<Case> {
        (0..self.n_cases()).map(|i| self.case(i)).collect()
    }
}

/// Point `index` of the grid of every combination of `grid`'s values (the last key fastest).
pub(crate) fn grid_point(
    grid: &BTreeMap<String, Vec<toml::Value>>,
    index: usize,
) -> Vec<(String, toml::Value)> {
    let mut rest = index;
    let mut out: Vec<(String, toml::Value)> = Vec::new();
    for (key, values) in grid.iter().rev() {
        out.push((key.clone(), values[rest % values.len()].clone()));
        rest /= values.len();
    }
    out.reverse();
    out
}

/// The study document of one case: `[sweep]` removed, each key set. Every key's parent must
/// exist in the document; the key itself may be new (a default made explicit).
pub fn case_document(text: &str, case: &Case) -> Result<String, (String, String)> {
    let mut doc: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| ("sweep".to_string(), e.to_string()))?;
    doc.remove("sweep");
    for (key, value) in &case.values {
        set_path(&mut doc, key, value.clone()).map_err(|r| (format!("sweep.{key}"), r))?;
    }
    toml::to_string(&doc).map_err(|e| ("sweep".to_string(), e.to_string()))
}

/// Sets the dotted `key` of `doc` to `value` (every parent must exist).
pub(crate) fn set_path(doc: &mut toml::Table, key: &str, value: toml::Value) -> Result<(), String> {
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(format!("`{key}` is not a dotted key path"));
    }
    let (last, parents) = parts.split_last().expect("non-empty");
    let mut here: &mut toml::Value = doc
        .get_mut(parents.first().copied().unwrap_or(last))
        .ok_or_else(|| format!("the study has no `{}`", parts[0]))?;
    if parents.is_empty() {
        *here = value;
        return Ok(());
    }
    for (depth, p) in parents.iter().enumerate().skip(1) {
        let so_far = parts[..=depth].join(".");
        here = match here {
            toml::Value::Table(t) => t
                .get_mut(*p)
                .ok_or_else(|| format!("the study has no `{so_far}`"))?,
            toml::Value::Array(a) => {
                let i: usize = p
                    .parse()
                    .map_err(|_| format!("`{so_far}`: an array needs a number here"))?;
                let n = a.len();
                a.get_mut(i)
                    .ok_or_else(|| format!("`{so_far}`: index {i} but only {n} entries"))?
            }
            _ => return Err(format!("`{so_far}` is a value, not a table")),
        };
    }
    match here {
        toml::Value::Table(t) => {
            t.insert(last.to_string(), value);
            Ok(())
        }
        toml::Value::Array(a) => {
            let i: usize = last
                .parse()
                .map_err(|_| format!("`{key}`: an array needs a number here"))?;
            let n = a.len();
            *a.get_mut(i)
                .ok_or_else(|| format!("`{key}`: index {i} but only {n} entries"))? = value;
            Ok(())
        }
        _ => Err(format!("the parent of `{key}` is a value, not a table")),
    }
}

/// The column name of a sweep key in the collected tables (`truth_contact.0.position_m` →
/// `truth_contact_0_position_m`).
pub fn column_name(key: &str) -> String {
    key.replace('.', "_")
}

/// The case values of one key as a column (integers stay integers, numbers become floats,
/// anything else its TOML text).
pub fn key_column(values: &[&toml::Value]) -> ColumnData {
    if values.iter().all(|v| v.is_integer()) {
        ColumnData::I64(values.iter().map(|v| v.as_integer().unwrap_or(0)).collect())
    } else if values.iter().all(|v| v.is_integer() || v.is_float()) {
        ColumnData::F64(
            values
                .iter()
                .map(|v| {
                    v.as_float()
                        .or_else(|| v.as_integer().map(|i| i as f64))
                        .unwrap_or(f64::NAN)
                })
                .collect(),
        )
    } else if values.iter().all(|v| v.is_bool()) {
        ColumnData::Bool(
            values
                .iter()
                .map(|v| v.as_bool().unwrap_or(false))
                .collect(),
        )
    } else {
        ColumnData::Str(
            values
                .iter()
                .map(|v| match v {
                    toml::Value::String(s) => s.clone(),
                    other => other.to_string(),
                })
                .collect(),
        )
    }
}

/// Which cases a `--shard K/N` runs: every N-th from K−1 (K is 1-based).
pub fn shard_cases(n_cases: usize, shard: Option<(usize, usize)>) -> Vec<usize> {
    match shard {
        None => (0..n_cases).collect(),
        Some((k, n)) => (0..n_cases).filter(|i| i % n == k - 1).collect(),
    }
}

/// Parses `K/N` (1 ≤ K ≤ N).
pub fn parse_shard(text: &str) -> Result<(usize, usize), String> {
    let (k, n) = text
        .split_once('/')
        .ok_or_else(|| format!("`{text}`: write the shard as K/N, e.g. 2/8"))?;
    let k: usize = k
        .trim()
        .parse()
        .map_err(|_| format!("`{text}`: K is not a number"))?;
    let n: usize = n
        .trim()
        .parse()
        .map_err(|_| format!("`{text}`: N is not a number"))?;
    if n == 0 || k == 0 || k > n {
        return Err(format!("`{text}`: need 1 <= K <= N"));
    }
    Ok((k, n))
}
