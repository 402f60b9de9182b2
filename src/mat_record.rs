//! MATLAB MAT v5 records (the `matfile` crate; compressed or not): named numeric variables
//! read as columns, each converted to SI from the unit the study states.

use std::path::Path;

use crate::measurement::MeasurementError;

/// A unit a record's variable may be in, and its factor to SI.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RecordUnit {
    /// Seconds.
    #[serde(rename = "s")]
    Second,
    /// Revolutions per minute → rad/s.
    #[serde(rename = "rpm")]
    Rpm,
    /// rad/s.
    #[serde(rename = "rad/s")]
    RadPerSecond,
    /// N·m.
    #[serde(rename = "N m")]
    NewtonMetre,
    /// N.
    #[serde(rename = "N")]
    Newton,
    /// kN → N.
    #[serde(rename = "kN")]
    Kilonewton,
}

impl RecordUnit {
    /// The factor that takes a value in this unit to SI.
    pub fn to_si(self) -> f64 {
        match self {
            Self::Rpm => std::f64::consts::PI / 30.0,
            Self::Kilonewton => 1e3,
            Self::Second | Self::RadPerSecond | Self::NewtonMetre | Self::Newton => 1.0,
        }
    }
}

/// Reads the real parts of `variables` (name, unit) from a MAT v5 file as SI columns of one
/// length. A missing or non-numeric variable, a complex or empty one, a matrix that is not a
/// vector, or columns of different lengths is an error naming the variable.
pub fn read_mat_columns(
    path: &Path,
    variables: &[(String, RecordUnit)],
) -> Result<Vec<Vec<f64>>, MeasurementError> {
    let err = |column: Option<&str>, reason: String| MeasurementError {
        file: path.to_path_buf(),
        row: None,
        column: column.map(str::to_string),
        reason,
    };
    let file = std::fs::File::open(path).map_err(|e| err(None, format!("cannot open: {e}")))?;
    let mat = matfile::MatFile::parse(std::io::BufReader::new(file))
        .map_err(|e| err(None, format!("not a readable MAT v5 file: {e}")))?;
    let mut columns: Vec<Vec<f64>> = Vec::with_capacity(variables.len());
    for (name, unit) in variables {
        let Some(array) = mat.find_by_name(name) else {
            let present: Vec<&str> = mat.arrays().iter().map(|a| a.name()).collect();
            return Err(err(
                Some(name),
                format!(
                    "no numeric variable of that name (the file has: {})",
                    present.join(", ")
                ),
            ));
        };
        let size = array.size();
        if size.iter().filter(|d| **d > 1).count() > 1 {
            return Err(err(Some(name), format!("a {size:?} matrix, not a vector")));
        }
        let values = numeric_real(array.data()).map_err(|r| err(Some(name), r))?;
        if values.is_empty() {
            return Err(err(Some(name), "empty".into()));
        }
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            return Err(MeasurementError {
                row: Some(i + 1),
                ..err(Some(name), format!("not a finite number: {}", values[i]))
            });
        }
        if let Some(first) = columns.first() {
            if first.len() != values.len() {
                return Err(err(
                    Some(name),
                    format!(
                        "{} samples where `{}` has {}",
                        values.len(),
                        variables[0].0,
                        first.len()
                    ),
                ));
            }
        }
        let f = unit.to_si();
        columns.push(values.into_iter().map(|v| v * f).collect());
    }
    Ok(columns)
}

/// The real values of a numeric array as f64 (a complex one is refused).
fn numeric_real(data: &matfile::NumericData) -> Result<Vec<f64>, String> {
    use matfile::NumericData as D;
    macro_rules! real {
        ($real:expr, $imag:expr) => {{
            if $imag.is_some() {
                return Err("complex values; a real channel is needed".into());
            }
            $real.iter().map(|v| *v as f64).collect()
        }};
    }
    Ok(match data {
        D::Double { real, imag } => real!(real, imag),
        D::Single { real, imag } => real!(real, imag),
        D::Int8 { real, imag } => real!(real, imag),
        D::UInt8 { real, imag } => real!(real, imag),
        D::Int16 { real, imag } => real!(real, imag),
        D::UInt16 { real, imag } => real!(real, imag),
        D::Int32 { real, imag } => real!(real, imag),
        D::UInt32 { real, imag } => real!(real, imag),
        D::Int64 { real, imag } => real!(real, imag),
        D::UInt64 { real, imag } => real!(real, imag),
    })
}
