//! Reading TOML input files with positions: every error names the file, the key and the line.

use std::collections::BTreeMap;
use std::ops::Range;
use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use toml::de::{DeTable, DeValue};

use crate::error::InputError;

/// A parsed TOML file that remembers where each key and value stands.
#[derive(Debug, Clone)]
pub struct TomlDocument {
    /// Where the text came from.
    pub path: PathBuf,
    /// The raw text.
    pub text: String,
    line_starts: Vec<usize>,
    /// dotted key path -> (span of the key, span of the value)
    spans: BTreeMap<String, (Range<usize>, Range<usize>)>,
}

impl TomlDocument {
    /// Reads and parses a file; a missing or empty file or a TOML syntax error is an [`InputError`].
    pub fn read(path: &Path) -> Result<Self, InputError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| InputError::file(path, format!("cannot read file: {e}")))?;
        Self::from_text(path, text)
    }

    /// Parses text that claims to come from `path`.
    pub fn from_text(path: &Path, text: String) -> Result<Self, InputError> {
        let mut line_starts = vec![0];
        line_starts.extend(text.match_indices('\n').map(|(i, _)| i + 1));
        let mut doc = Self {
            path: path.to_path_buf(),
            text,
            line_starts,
            spans: BTreeMap::new(),
        };
        if doc.text.trim().is_empty() {
            return Err(InputError::file(path, "the file is empty"));
        }
        let parsed = DeTable::parse(&doc.text).map_err(|e| {
            let line = e.span().map(|s| doc.line_of_offset(s.start));
            InputError {
                file: path.to_path_buf(),
                key: None,
                line,
                reason: e.message().trim().to_string(),
            }
        })?;
        let mut spans = BTreeMap::new();
        collect_spans(parsed.get_ref(), "", &mut spans);
        doc.spans = spans;
        Ok(doc)
    }

    /// 1-based line of a byte offset.
    pub fn line_of_offset(&self, offset: usize) -> usize {
        match self.line_starts.binary_search(&offset) {
            Ok(i) => i + 1,
            Err(i) => i,
        }
    }

    /// 1-based line where `key` (a dotted path) is written, if it is written.
    pub fn line_of_key(&self, key: &str) -> Option<usize> {
        self.spans
            .get(key)
            .map(|(k, _)| self.line_of_offset(k.start))
    }

    /// The bytes `key` and everything below it are written in, from the start of the key's
    /// line to the end of its last value; None where the key is not written.
    pub fn extent_of(&self, key: &str) -> Option<Range<usize>> {
        let (k, v) = self.spans.get(key)?;
        let below = format!("{key}.");
        let end = self
            .spans
            .iter()
            .filter(|(name, _)| name.starts_with(&below))
            .map(|(_, (_, v))| v.end)
            .fold(v.end.max(k.end), usize::max);
        let line_start = self.line_starts[self.line_of_offset(k.start) - 1];
        Some(line_start..end)
    }

    /// The keys (dotted paths) written inside `range`.
    pub fn keys_within(&self, range: &Range<usize>) -> Vec<String> {
        self.spans
            .iter()
            .filter(|(_, (k, _))| range.contains(&k.start))
            .map(|(name, _)| name.clone())
            .collect()
    }

    /// Whether the key is written in the file.
    pub fn has_key(&self, key: &str) -> bool {
        self.spans.contains_key(key)
    }

    /// An error about `key` in this file, located at its line (or its nearest written parent).
    pub fn error(&self, key: &str, reason: impl Into<String>) -> InputError {
        let mut line = self.line_of_key(key);
        let mut parent = key;
        while line.is_none() {
            match parent.rfind('.') {
                Some(i) => {
                    parent = &parent[..i];
                    line = self.line_of_key(parent);
                }
                None => break,
            }
        }
        InputError {
            file: self.path.clone(),
            key: Some(key.to_string()),
            line,
            reason: reason.into(),
        }
    }

    /// Deserializes the whole document; serde errors (unknown keys, wrong types, missing keys)
    /// come back with the key path and line of the innermost key at the error position.
    pub fn deserialize<T: DeserializeOwned>(&self) -> Result<T, InputError> {
        toml::from_str::<T>(&self.text).map_err(|e| {
            let (key, line) = match e.span() {
                Some(span) => (
                    self.key_at(span.start),
                    Some(self.line_of_offset(span.start)),
                ),
                None => (None, None),
            };
            InputError {
                file: self.path.clone(),
                key,
                line,
                reason: e.message().trim().to_string(),
            }
        })
    }

    /// The innermost key whose key or value span contains `offset`.
    fn key_at(&self, offset: usize) -> Option<String> {
        self.spans
            .iter()
            .filter(|(_, (k, v))| k.contains(&offset) || v.contains(&offset) || v.start == offset)
            .min_by_key(|(_, (k, v))| {
                if k.contains(&offset) {
                    k.len()
                } else {
                    v.len()
                }
            })
            .map(|(name, _)| name.clone())
    }
}

fn collect_spans(
    table: &DeTable<'_>,
    prefix: &str,
    out: &mut BTreeMap<String, (Range<usize>, Range<usize>)>,
) {
    for (key, value) in table.iter() {
        let path = if prefix.is_empty() {
            key.get_ref().to_string()
        } else {
            format!("{prefix}.{}", key.get_ref())
        };
        out.insert(path.clone(), (key.span(), value.span()));
        collect_value(value.get_ref(), &path, out);
    }
}

fn collect_value(
    value: &DeValue<'_>,
    path: &str,
    out: &mut BTreeMap<String, (Range<usize>, Range<usize>)>,
) {
    match value {
        DeValue::Table(t) => collect_spans(t, path, out),
        DeValue::Array(items) => {
            for (i, item) in items.iter().enumerate() {
                let p = format!("{path}[{i}]");
                out.insert(p.clone(), (item.span(), item.span()));
                collect_value(item.get_ref(), &p, out);
            }
        }
        _ => {}
    }
}

/// Resolves `reference` relative to the directory of `base_file` (absolute paths stay as they are).
pub fn resolve_relative(base_file: &Path, reference: &str) -> PathBuf {
    let r = Path::new(reference);
    if r.is_absolute() {
        r.to_path_buf()
    } else {
        base_file.parent().unwrap_or_else(|| Path::new(".")).join(r)
    }
}
