//! The paper's printed tables (`data/reference/paper_tables.toml`), with their tolerances.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::InputError;
use crate::input::TomlDocument;

/// One row of Table 3.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Table3Row {
    /// Mode index as printed (λ_1 = 0 is the rigid mode; the table starts at 2).
    pub mode: usize,
    /// Printed λ.
    pub lambda: f64,
    /// Printed f [Hz].
    pub freq_hz: f64,
    /// Absolute tolerance on λ.
    pub lambda_abs_tol: f64,
    /// Absolute tolerance on f [Hz] (if given).
    #[serde(default)]
    pub freq_hz_abs_tol: Option<f64>,
    /// Relative tolerance on f (if given).
    #[serde(default)]
    pub freq_hz_rel_tol: Option<f64>,
    /// Why the tolerance is what it is.
    #[serde(default)]
    pub note: Option<String>,
}

/// Table 3.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Table3 {
    /// Where it is printed.
    pub source: String,
    /// The bench variant that reproduces the printed digits.
    pub variant_reproducing: String,
    /// Rows.
    pub rows: Vec<Table3Row>,
}

/// One row of Table 4.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Table4Row {
    /// N.
    pub n_dof: usize,
    /// Printed λ_pc.
    pub lambdas: Vec<f64>,
    /// Printed Ψ_obj,min.
    pub psi_obj: f64,
    /// Printed n_conv.
    pub n_conv: u64,
    /// Remark.
    #[serde(default)]
    pub note: Option<String>,
}

/// Table 4.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Table4 {
    /// Where it is printed.
    pub source: String,
    /// Relative tolerance of the fitted λ_pc against the continuous λ.
    pub lambda_rel_tol: f64,
    /// Rows.
    pub rows: Vec<Table4Row>,
}

/// One row of Table 5.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Table5Row {
    /// N.
    pub n_dof: usize,
    /// Printed c_j [N·m·s/rad presumably; units not printed].
    pub c: Vec<f64>,
    /// Printed Φ_obj,min.
    pub phi_obj: f64,
    /// Printed n_conv.
    pub n_conv: u64,
}

/// Table 5.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Table5 {
    /// Where it is printed.
    pub source: String,
    /// Why it is compared but not asserted.
    pub note: String,
    /// Rows.
    pub rows: Vec<Table5Row>,
}

/// The reference file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PaperTables {
    /// The paper.
    pub source: String,
    /// Table 3.
    pub table3: Table3,
    /// Table 4.
    pub table4: Table4,
    /// Table 5.
    pub table5: Table5,
}

impl PaperTables {
    /// Reads and parses the reference file.
    pub fn load(path: &Path) -> Result<Self, InputError> {
        TomlDocument::read(path)?.deserialize()
    }
}
