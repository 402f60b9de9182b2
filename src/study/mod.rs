//! Study files: a typed spec per kind ([`spec`]), validated with file/key/line; the kinds'
//! runs ([`kinds`]: spec → library inputs, report → tables and recording); the runner (run
//! folder, manifest, sinks) and sweeps.
//!
//! Dependencies run one way: `runner` → `kinds` → (`spec`, `output`, the library); `spec` knows
//! nothing of runs.

pub mod kinds;
pub mod layout;
pub mod output;
pub mod plant;
pub mod quick;
pub mod runner;
pub mod spec;
pub mod sweep;
pub mod sweep_merge;
pub mod sweep_recording;
pub mod sweep_run;
pub mod sweep_summary;

use std::path::{Path, PathBuf};

pub use spec::{StudyHeader, StudyKind, StudySpec};

use crate::bench::{Bench, BenchSelection};
use crate::drillstring::record::StringRecord;
use crate::drillstring::DrillString;
use crate::error::{Error, InputError};
use crate::input::{resolve_relative, TomlDocument};
use crate::study::sweep::SweepSection;

/// What a study is about: the lab bench or a field string, loaded and validated.
#[derive(Debug, Clone)]
#[allow(clippy::large_enum_variant)] // one per study, built once at load
pub enum Subject {
    /// The bench (`[bench]`), resolved with variant and overrides.
    Bench(Bench),
    /// A field string (`[string]`): the file's record, its document (for error positions) and
    /// the string built with the study's BHA convention and measured depth.
    String {
        /// The string file as read.
        record: Box<StringRecord>,
        /// Its parsed document.
        document: Box<TomlDocument>,
        /// The string.
        string: Box<DrillString>,
    },
    /// A test rig (`[rig]`): its record file (read when the study runs).
    Rig {
        /// The record.
        record_file: PathBuf,
    },
}

/// A validated study: the file, the typed spec with every default and file path resolved, and
/// the loaded bench or string.
#[derive(Debug, Clone)]
pub struct Study {
    /// Where it came from.
    pub path: PathBuf,
    /// The parsed document (for error positions and sweeps).
    pub document: TomlDocument,
    /// Study name.
    pub name: String,
    /// The typed, resolved spec.
    pub spec: StudySpec,
    /// The bench or the string.
    pub subject: Subject,
    /// Path of the bench or string file.
    pub subject_path: PathBuf,
    /// Path of the reference tables, if any.
    pub reference_path: Option<PathBuf>,
    /// The name of its recording, if not `name` (a sweep case: `<study>/case_<k>`).
    pub recording_name: Option<String>,
    /// The file's `[quick]` overrides (empty: the study has no quick variant).
    pub quick: Vec<(String, toml::Value)>,
    /// Whether this is the quick variant of its file (the overrides applied).
    pub is_quick_variant: bool,
}

impl Study {
    /// Reads, parses and validates a study file; nothing runs.
    pub fn load(path: &Path) -> Result<Self, InputError> {
        Self::from_document(TomlDocument::read(path)?)
    }

    /// Parses and validates study text that claims to come from `path` (relative references
    /// resolve against it); used for the cases of a sweep.
    pub fn load_text(path: &Path, text: String) -> Result<Self, InputError> {
        Self::from_document(TomlDocument::from_text(path, text)?)
    }

    fn from_document(document: TomlDocument) -> Result<Self, InputError> {
        let original = document.clone();
        let (document, quick) = quick::split(document)?;
        let mut study = Self::from_sections(document)?;
        study.quick = quick;
        // the variant must load as a study of its own: bad input before anything runs
        if !study.quick.is_empty() {
            study.quick_variant_of(&original)?;
        }
        Ok(study)
    }

    /// The quick variant (`[quick]` applied), or None where the file has no `[quick]`.
    pub fn quick_variant(&self) -> Result<Option<Self>, InputError> {
        if self.quick.is_empty() {
            return Ok(None);
        }
        let original = TomlDocument::read(&self.path).unwrap_or_else(|_| self.document.clone());
        self.quick_variant_of(&original).map(Some)
    }

    /// The quick variant, errors located in `original` (the file as written).
    fn quick_variant_of(&self, original: &TomlDocument) -> Result<Self, InputError> {
        let text = quick::variant_text(&self.document.text, &self.quick)
            .map_err(|(key, reason)| original.error(&key, reason))?;
        let mut variant = TomlDocument::from_text(&self.path, text)
            .and_then(Self::from_sections)
            .map_err(|e| {
                // at the override the error is about, where it is one
                let at = e
                    .key
                    .as_deref()
                    .and_then(|inner| quick::override_of(&self.quick, inner))
                    .map_or(quick::QUICK.to_string(), |k| format!("quick.{k}"));
                original.error(
                    &at,
                    format!(
                        "the quick variant is not a valid study: {}{}",
                        e.key.map(|k| format!("{k}: ")).unwrap_or_default(),
                        e.reason
                    ),
                )
            })?;
        variant.name = self.name.clone();
        variant.spec.header_mut().name = Some(self.name.clone());
        variant.quick = self.quick.clone();
        variant.is_quick_variant = true;
        Ok(variant)
    }

    fn from_sections(document: TomlDocument) -> Result<Self, InputError> {
        let path = document.path.clone();
        let mut spec = StudySpec::parse(&document)?;
        let name = match &spec.header().name {
            Some(n) if n.trim().is_empty() => {
                return Err(document.error("study.name", "must not be empty"))
            }
            Some(n) if n.contains(['/', '\\']) || n.starts_with('.') => {
                return Err(
                    document.error("study.name", "must be a plain name (no path separators)")
                )
            }
            Some(n) => n.clone(),
            None => path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "study".into()),
        };
        if let Some(sw) = spec.sweep() {
            sw.validate()
                .map_err(|(key, reason)| document.error(&key, reason))?;
            // every key must land in the document: try the first case
            sweep::case_document(&document.text, &sw.case(0))
                .map_err(|(key, reason)| document.error(&key, reason))?;
        }
        let rig = spec.rig_ref().cloned();
        let (subject, subject_path, length_m) = match spec.string_ref().cloned() {
            None if rig.is_some() => rig_subject(&document, &path, rig.as_ref().expect("checked"))?,
            Some(string_ref) => {
                let path_s = resolve_relative(&path, &string_ref.file);
                if !path_s.is_file() {
                    return Err(document.error(
                        "string.file",
                        format!("string file {} does not exist", path_s.display()),
                    ));
                }
                if same_file(&path_s, &path) {
                    return Err(
                        document.error("string.file", "the study references itself as its string")
                    );
                }
                let (record, string_doc) = StringRecord::load(&path_s)?;
                if let Some(md) = string_ref.measured_depth_m {
                    if !(md.is_finite() && md > 0.0) {
                        return Err(document.error(
                            "string.measured_depth_m",
                            format!("{md}: must be finite and > 0"),
                        ));
                    }
                }
                let string = record
                    .build(&string_doc, string_ref.bha, string_ref.measured_depth_m)
                    .map_err(|e| {
                        if string_ref.measured_depth_m.is_some()
                            && e.key.as_deref() == Some("measured_depth_m")
                        {
                            document.error("string.measured_depth_m", e.reason)
                        } else {
                            e
                        }
                    })?;
                let string = string_ref.model_form.apply(&string).map_err(|e| {
                    document.error(&format!("string.model_form.{}", e.parameter), e.to_string())
                })?;
                let string = match string_ref.wall_friction_coefficient {
                    Some(mu) => {
                        let mut s = string;
                        s.wall_friction.static_coefficient = mu;
                        s.validate().map_err(|e| {
                            document.error("string.wall_friction_coefficient", e.to_string())
                        })?;
                        s
                    }
                    None => string,
                };
                let md = string.measured_depth_m();
                (
                    Subject::String {
                        record: Box::new(record),
                        document: Box::new(string_doc),
                        string: Box::new(string),
                    },
                    path_s,
                    md,
                )
            }
            None => {
                let bench_ref = spec
                    .bench_ref()
                    .cloned()
                    .ok_or_else(|| document.error("bench", "missing section [bench]"))?;
                let bench_path = resolve_relative(&path, &bench_ref.file);
                if !bench_path.is_file() {
                    return Err(document.error(
                        "bench.file",
                        format!("bench file {} does not exist", bench_path.display()),
                    ));
                }
                if same_file(&bench_path, &path) {
                    return Err(
                        document.error("bench.file", "the study references itself as its bench")
                    );
                }
                for (key, value) in &bench_ref.overrides {
                    if !value.is_finite() {
                        return Err(document
                            .error(&format!("bench.overrides.{key}"), "value is not finite"));
                    }
                }
                let selection = BenchSelection {
                    variant: bench_ref.variant.clone(),
                    overrides: bench_ref.overrides.clone(),
                };
                let bench = Bench::load(&bench_path, &selection, Some((&document, "bench")))?;
                let l = bench.shaft_length_m;
                (Subject::Bench(bench), bench_path, l)
            }
        };
        let reference_path = spec
            .validate(&path, length_m)
            .map_err(|(key, reason)| document.error(&key, reason))?;
        spec.header_mut().name = Some(name.clone());
        check_design_protocols(&document, &spec)?;
        Ok(Self {
            path,
            document,
            name,
            spec,
            subject,
            subject_path,
            reference_path,
            recording_name: None,
            quick: Vec::new(),
            is_quick_variant: false,
        })
    }

    /// Protocol `values` of this design study (None: its own) as an information study.
    pub fn design_protocol(
        &self,
        values: Option<&[(String, toml::Value)]>,
    ) -> Result<Self, InputError> {
        design_protocol(&self.document, &self.spec, values.unwrap_or(&[]))
    }

    /// The bench (an error for a field study).
    pub fn bench(&self) -> Result<&Bench, Error> {
        match &self.subject {
            Subject::Bench(b) => Ok(b),
            Subject::String { .. } | Subject::Rig { .. } => Err(Error::Run(format!(
                "study {} is not about the bench",
                self.name
            ))),
        }
    }

    /// The field string (an error for a bench study).
    pub fn drill_string(&self) -> Result<&DrillString, Error> {
        match &self.subject {
            Subject::String { string, .. } => Ok(string),
            Subject::Bench(_) | Subject::Rig { .. } => Err(Error::Run(format!(
                "study {} is not about a field string",
                self.name
            ))),
        }
    }

    /// The subject's record as TOML, for the manifest.
    pub fn subject_record(&self) -> Result<toml::Value, toml::ser::Error> {
        match &self.subject {
            Subject::Bench(b) => toml::Value::try_from(&b.record),
            Subject::String { record, .. } => toml::Value::try_from(record.as_ref()),
            Subject::Rig { record_file } => toml::Value::try_from(
                [("record_file", record_file.display().to_string())]
                    .into_iter()
                    .collect::<std::collections::BTreeMap<_, _>>(),
            ),
        }
    }

    /// The paper's printed tables, if the study names a reference file.
    pub fn reference_tables(&self) -> Result<Option<crate::reference::PaperTables>, InputError> {
        self.reference_path
            .as_deref()
            .map(crate::reference::PaperTables::load)
            .transpose()
    }

    /// The kind.
    pub fn kind(&self) -> StudyKind {
        self.spec.kind()
    }

    /// `[sweep]`, if any.
    pub fn sweep(&self) -> Option<&SweepSection> {
        self.spec.sweep()
    }

    /// What it reproduces or shows.
    pub fn description(&self) -> &str {
        &self.spec.header().description
    }
}

fn same_file(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(x), Ok(y)) => x == y,
        _ => false,
    }
}

/// Expands the command-line arguments (files or folders) into study files, sorted.
pub fn collect_study_files(args: &[PathBuf]) -> Result<Vec<PathBuf>, InputError> {
    let mut out = Vec::new();
    for a in args {
        if a.is_dir() {
            let mut files: Vec<PathBuf> = std::fs::read_dir(a)
                .map_err(|e| InputError::file(a, format!("cannot list folder: {e}")))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|x| x == "toml"))
                // hidden files (editor backups, scratch studies) are not shipped studies
                .filter(|p| {
                    !p.file_name()
                        .is_some_and(|n| n.to_string_lossy().starts_with('.'))
                })
                .collect();
            files.sort();
            if files.is_empty() {
                return Err(InputError::file(a, "folder holds no study files (*.toml)"));
            }
            out.extend(files);
        } else if a.is_file() {
            out.push(a.clone());
        } else {
            return Err(InputError::file(a, "no such file or folder"));
        }
    }
    Ok(out)
}

/// The subject of a rig study: its record, which must exist and hold the named variables
/// (read once here, so that a wrong name is bad input at its key, not a failed run).
fn rig_subject(
    document: &TomlDocument,
    path: &Path,
    rig: &spec::RigSection,
) -> Result<(Subject, PathBuf, f64), InputError> {
    let file = resolve_relative(path, &rig.file);
    if !file.is_file() {
        let hint = if rig.source.is_empty() {
            String::new()
        } else {
            format!(" ({})", rig.source)
        };
        return Err(document.error(
            "rig.file",
            format!("record {} does not exist{hint}", file.display()),
        ));
    }
    let v = &rig.variables;
    let keys = [
        ("time", &v.time),
        ("top_speed", &v.top_speed),
        ("bit_speed", &v.bit_speed),
        ("bit_torque", &v.bit_torque),
        ("weight_on_bit", &v.weight_on_bit),
    ];
    let names: Vec<(String, crate::mat_record::RecordUnit)> = keys
        .iter()
        .map(|(_, r)| (r.variable.clone(), r.unit))
        .collect();
    if let Err(e) = crate::mat_record::read_mat_columns(&file, &names) {
        let key = keys
            .iter()
            .find(|(_, r)| e.column.as_deref() == Some(r.variable.as_str()))
            .map_or("rig.file".to_string(), |(k, _)| {
                format!("rig.variables.{k}")
            });
        return Err(document.error(&key, e.to_string()));
    }
    Ok((
        Subject::Rig {
            record_file: file.clone(),
        },
        file,
        1.0,
    ))
}

/// Protocol `values` of the design study `spec` as an information study; a bad value is bad
/// input at `design.variables` naming the protocol.
fn design_protocol(
    document: &TomlDocument,
    spec: &StudySpec,
    values: &[(String, toml::Value)],
) -> Result<Study, InputError> {
    let kind = if spec.kind().is_field() {
        "field_information"
    } else {
        "information_limit"
    };
    let bad = |reason: String| {
        let which = if values.is_empty() {
            "the default".to_string()
        } else {
            values
                .iter()
                .map(|(k, v)| format!("{k} = {v}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        document.error("design.variables", format!("protocol {which}: {reason}"))
    };
    let text = spec::design::protocol_study_text(&document.text, values, kind).map_err(bad)?;
    Study::load_text(&document.path, text).map_err(|e| {
        bad(match &e.key {
            Some(k) => format!("{k}: {}", e.reason),
            None => e.reason.clone(),
        })
    })
}

/// Every protocol of a design study's grid loads as a study (bad input otherwise).
fn check_design_protocols(document: &TomlDocument, spec: &StudySpec) -> Result<(), InputError> {
    let design = match spec {
        StudySpec::Design(s) => &s.design,
        StudySpec::FieldDesign(s) => &s.design,
        _ => return Ok(()),
    };
    design_protocol(document, spec, &[])?;
    for i in 0..design.grid_size() {
        design_protocol(document, spec, &design.protocol(i))?;
    }
    Ok(())
}
