//! A study's quick variant: `[quick]` holds dotted keys of the study with the values its quick
//! run uses (fewer points, a coarser check), applied with `drillprobe run --quick` and by the
//! `paper` job; `drillprobe run` without it runs the study as written.
//!
//! ```toml
//! [quick]   # what `--quick` changes, each key as a sweep case would set it
//! "simulation.convergence_elements" = 0
//! "information.levels_n_m" = [0.05]
//! ```
//! Each key is quoted whole (a dotted path into the study); its value replaces the key's value
//! whole, a table included. The study's own sections are parsed with `[quick]` blanked out (lines kept, so every error
//! still names its line); the variant is validated as a study of its own when the file loads.

use std::ops::Range;

use crate::error::InputError;
use crate::input::TomlDocument;

/// The key of the quick variant's table.
pub const QUICK: &str = "quick";

/// The document with `[quick]` blanked (spaces, newlines kept) and the overrides it held, in
/// the file's order. Bad input: `[quick]` not a table of values, or written in pieces between
/// other keys.
pub fn split(
    document: TomlDocument,
) -> Result<(TomlDocument, Vec<(String, toml::Value)>), InputError> {
    let Some(range) = document.extent_of(QUICK) else {
        return Ok((document, Vec::new()));
    };
    if let Some(other) = document
        .keys_within(&range)
        .into_iter()
        .find(|k| k != QUICK && !k.starts_with("quick."))
    {
        return Err(document.error(
            QUICK,
            format!("[quick] must be one table: `{other}` is written inside it"),
        ));
    }
    let table: toml::Table = document
        .text
        .parse()
        .map_err(|e: toml::de::Error| document.error(QUICK, e.to_string()))?;
    let overrides = match table.get(QUICK) {
        Some(toml::Value::Table(t)) => t.clone().into_iter().collect::<Vec<_>>(),
        _ => return Err(document.error(QUICK, "must be a table of dotted keys and values")),
    };
    if overrides.is_empty() {
        return Err(document.error(QUICK, "is empty: give the keys the quick run changes"));
    }
    let blanked = blank(&document.text, &range);
    let stripped = TomlDocument::from_text(&document.path, blanked)?;
    // order as written (the table is sorted by key)
    let mut ordered = overrides;
    ordered.sort_by_key(|(k, _)| document.line_of_key(&format!("quick.{k}")));
    Ok((stripped, ordered))
}

/// `text` with every character of `range` but its newlines replaced by a space.
fn blank(text: &str, range: &Range<usize>) -> String {
    text.char_indices()
        .map(|(i, c)| {
            if range.contains(&i) && c != '\n' {
                ' '
            } else {
                c
            }
        })
        .collect()
}

/// The study text `text` (without `[quick]`) with the overrides set; Err: the override's key
/// and why it cannot be set.
pub fn variant_text(
    text: &str,
    overrides: &[(String, toml::Value)],
) -> Result<String, (String, String)> {
    let mut doc: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| (QUICK.to_string(), e.to_string()))?;
    for (key, value) in overrides {
        crate::study::sweep::set_path(&mut doc, key, value.clone())
            .map_err(|r| (format!("quick.{key}"), r))?;
    }
    toml::to_string(&doc).map_err(|e| (QUICK.to_string(), e.to_string()))
}

/// The overrides as one line for a manifest note or a caption (`key = value; …`).
pub fn describe(overrides: &[(String, toml::Value)]) -> String {
    overrides
        .iter()
        .map(|(k, v)| format!("{k} = {v}"))
        .collect::<Vec<_>>()
        .join("; ")
}

/// The override whose key is `key`, lies above it or below it, if any.
pub fn override_of<'a>(overrides: &'a [(String, toml::Value)], key: &str) -> Option<&'a str> {
    overrides.iter().map(|(k, _)| k.as_str()).find(|k| {
        *k == key || key.starts_with(&format!("{k}.")) || k.starts_with(&format!("{key}."))
    })
}
