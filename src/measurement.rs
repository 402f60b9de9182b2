//! Motor-side measurement files (CSV or Parquet, read with polars): `time_s, voltage_v` and at
//! least one of `current_a, drive_speed_rad_s`, SI units, possibly non-uniform sampling.
//! Every rejection names the file, the row (1-based data row) or the column, and the reason.

use std::path::{Path, PathBuf};

use polars::prelude::*;

use serde::{Deserialize, Serialize};

use crate::record::{ColumnData, Table};

/// The recognized channels and their SI column names.
pub const CHANNELS: [&str; 4] = ["time_s", "voltage_v", "current_a", "drive_speed_rad_s"];

/// A measured (and predicted) signal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Channel {
    /// Armature current i [A].
    #[serde(rename = "current_a")]
    Current,
    /// Drive speed ω_d [rad/s] (the gearbox output).
    #[serde(rename = "drive_speed_rad_s")]
    DriveSpeed,
    /// Surface (top-drive) torque τ of a field string [N·m].
    #[serde(rename = "surface_torque_n_m")]
    SurfaceTorque,
    /// Surface (top-drive) speed ω_0 of a field string [rad/s].
    #[serde(rename = "surface_speed_rad_s")]
    SurfaceSpeed,
    /// Bit speed ω_b of a test rig [rad/s].
    #[serde(rename = "bit_speed_rad_s")]
    BitSpeed,
    /// Torque on bit of a test rig (its torque sensor above the bit) [N·m].
    #[serde(rename = "bit_torque_n_m")]
    BitTorque,
}

impl Channel {
    /// The bench's channels, in table order.
    pub const ALL: [Channel; 2] = [Channel::Current, Channel::DriveSpeed];
    /// A field string's surface channels, in table order.
    pub const FIELD: [Channel; 2] = [Channel::SurfaceTorque, Channel::SurfaceSpeed];
    /// A test rig's bit channels, in table order.
    pub const RIG: [Channel; 2] = [Channel::BitSpeed, Channel::BitTorque];

    /// Column name (SI unit in the name).
    pub fn name(&self) -> &'static str {
        match self {
            Self::Current => "current_a",
            Self::DriveSpeed => "drive_speed_rad_s",
            Self::SurfaceTorque => "surface_torque_n_m",
            Self::SurfaceSpeed => "surface_speed_rad_s",
            Self::BitSpeed => "bit_speed_rad_s",
            Self::BitTorque => "bit_torque_n_m",
        }
    }

    /// SI unit.
    pub fn unit(&self) -> &'static str {
        match self {
            Self::Current => "A",
            Self::DriveSpeed | Self::SurfaceSpeed | Self::BitSpeed => "rad/s",
            Self::SurfaceTorque | Self::BitTorque => "N·m",
        }
    }

    /// Parses a column name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL
            .into_iter()
            .chain(Self::FIELD)
            .chain(Self::RIG)
            .find(|c| c.name() == name)
    }
}

/// A measurement file that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}{}{}: {reason}", file.display(), row.map(|r| format!(": row {r}")).unwrap_or_default(), column.as_ref().map(|c| format!(": column `{c}`")).unwrap_or_default())]
pub struct MeasurementError {
    /// The file.
    pub file: PathBuf,
    /// The 1-based data row (header excluded), when one row is at fault.
    pub row: Option<usize>,
    /// The column, when one column is at fault.
    pub column: Option<String>,
    /// What is wrong.
    pub reason: String,
}

/// Motor-side signals on one time base.
#[derive(Debug, Clone, PartialEq)]
pub struct Measurement {
    /// Where it came from.
    pub file: PathBuf,
    /// t [s], strictly increasing.
    pub time_s: Vec<f64>,
    /// v_A [V].
    pub voltage_v: Vec<f64>,
    /// i [A], if measured.
    pub current_a: Option<Vec<f64>>,
    /// ω_d [rad/s] (gearbox output), if measured.
    pub drive_speed_rad_s: Option<Vec<f64>>,
}

impl Measurement {
    /// Reads and validates a CSV or Parquet file (by extension).
    pub fn read(path: &Path) -> Result<Self, MeasurementError> {
        let file = FileFrame::read_rows(path)?;
        // a column that names a channel with another unit is an error, not silently ignored
        for name in file.frame.get_column_names() {
            let name = name.as_str();
            if CHANNELS.contains(&name) {
                continue;
            }
            for channel in CHANNELS {
                let base = channel.rsplit_once('_').map(|(b, _)| b).unwrap_or(channel);
                let base = if channel == "drive_speed_rad_s" {
                    "drive_speed"
                } else {
                    base
                };
                if name.starts_with(&format!("{base}_")) || name == base {
                    return Err(file.error(
                        None,
                        Some(name),
                        format!("unknown unit: the channel is read in SI as `{channel}`"),
                    ));
                }
            }
        }
        let time_s = file.required("time_s", REQUIRED)?;
        let voltage_v = file.required("voltage_v", REQUIRED)?;
        let current_a = file.optional("current_a")?;
        let drive_speed_rad_s = file.optional("drive_speed_rad_s")?;
        if current_a.is_none() && drive_speed_rad_s.is_none() {
            return Err(file.error(
                None,
                None,
                "neither `current_a` nor `drive_speed_rad_s` is present: nothing to estimate from",
            ));
        }
        check_time_base(path, &time_s)?;
        Ok(Self {
            file: path.to_path_buf(),
            time_s,
            voltage_v,
            current_a,
            drive_speed_rad_s,
        })
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.time_s.len()
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.time_s.is_empty()
    }

    /// The measurement as a table named `name` (for the sinks: Parquet + CSV).
    pub fn to_table(&self, name: &str) -> Table {
        let mut t = Table::new(name)
            .with("time_s", ColumnData::F64(self.time_s.clone()))
            .with("voltage_v", ColumnData::F64(self.voltage_v.clone()));
        if let Some(i) = &self.current_a {
            t = t.with("current_a", ColumnData::F64(i.clone()));
        }
        if let Some(w) = &self.drive_speed_rad_s {
            t = t.with("drive_speed_rad_s", ColumnData::F64(w.clone()));
        }
        t
    }
}

impl Measurement {
    /// The values of a channel, if measured.
    pub fn channel(&self, c: Channel) -> Option<&[f64]> {
        match c {
            Channel::Current => self.current_a.as_deref(),
            Channel::DriveSpeed => self.drive_speed_rad_s.as_deref(),
            // a bench measurement has no surface or rig channels (field and rig data:
            // `MeasuredData` directly)
            _ => None,
        }
    }

    /// The channels present, in [`Channel::ALL`] order.
    pub fn channels(&self) -> Vec<Channel> {
        Channel::ALL
            .into_iter()
            .filter(|c| self.channel(*c).is_some())
            .collect()
    }

    /// Keeps only the channels in `keep` (the others are dropped).
    pub fn retain_channels(&mut self, keep: &[Channel]) {
        if !keep.contains(&Channel::Current) {
            self.current_a = None;
        }
        if !keep.contains(&Channel::DriveSpeed) {
            self.drive_speed_rad_s = None;
        }
    }
}

/// One measured channel with its noise level (the misfit weight 1/σ).
#[derive(Debug, Clone, PartialEq)]
pub struct MeasuredChannel {
    /// Which channel.
    pub channel: Channel,
    /// The samples.
    pub values: Vec<f64>,
    /// σ of its noise (> 0), in the channel's unit.
    pub sigma: f64,
}

/// What a misfit compares with: the time base, the input, and the weighted channels.
#[derive(Debug, Clone, PartialEq)]
pub struct MeasuredData {
    /// Where the data came from.
    pub file: PathBuf,
    /// t [s].
    pub time_s: Vec<f64>,
    /// v_A [V] (the input the protocol applied).
    pub voltage_v: Vec<f64>,
    /// The channels used, in [`Channel::ALL`] order.
    pub channels: Vec<MeasuredChannel>,
}

impl MeasuredData {
    /// Every channel of `m` with its σ from `sigma` (a channel without σ > 0 is an error).
    pub fn new(m: &Measurement, sigma: impl Fn(Channel) -> f64) -> Result<Self, String> {
        let mut channels = Vec::new();
        for c in m.channels() {
            let s = sigma(c);
            if !(s.is_finite() && s > 0.0) {
                return Err(format!(
                    "channel {}: the misfit weight 1/sigma needs sigma > 0, got {s}",
                    c.name()
                ));
            }
            channels.push(MeasuredChannel {
                channel: c,
                values: m.channel(c).map(<[f64]>::to_vec).unwrap_or_default(),
                sigma: s,
            });
        }
        if channels.is_empty() {
            return Err("no channel to fit".into());
        }
        Ok(Self {
            file: m.file.clone(),
            time_s: m.time_s.clone(),
            voltage_v: m.voltage_v.clone(),
            channels,
        })
    }

    /// Number of samples per channel.
    pub fn len(&self) -> usize {
        self.time_s.len()
    }

    /// The number of values of each channel, in order (the blocks of a stacked residual).
    pub fn channel_lengths(&self) -> Vec<usize> {
        self.channels.iter().map(|c| c.values.len()).collect()
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.time_s.is_empty()
    }

    /// The channels, in order.
    pub fn channel_list(&self) -> Vec<Channel> {
        self.channels.iter().map(|c| c.channel).collect()
    }

    /// The values of a channel, if used.
    pub fn values(&self, c: Channel) -> Option<&[f64]> {
        self.channels
            .iter()
            .find(|m| m.channel == c)
            .map(|m| m.values.as_slice())
    }

    /// σ of a channel, if used.
    pub fn sigma(&self, c: Channel) -> Option<f64> {
        self.channels
            .iter()
            .find(|m| m.channel == c)
            .map(|m| m.sigma)
    }

    /// Total number of residuals (channels × samples).
    pub fn residual_count(&self) -> usize {
        self.channels.len() * self.len()
    }
}

/// A voltage table `time_s, voltage_v` (CSV or Parquet, by extension), rows by increasing
/// time; a rejection names the file, the 1-based data row and the column, like a measurement's.
pub fn read_voltage_table(path: &Path) -> Result<(Vec<f64>, Vec<f64>), MeasurementError> {
    let file = FileFrame::read(path)?;
    let missing = "required column is missing (the table needs time_s and voltage_v, SI units)";
    let t = file.required("time_s", missing)?;
    let v = file.required("voltage_v", missing)?;
    if t.is_empty() {
        return Err(file.error(None, None, "the voltage table has no rows"));
    }
    Ok((t, v))
}

/// The reason given for a missing required column.
const REQUIRED: &str = "required column is missing";

/// A measurement file read into a frame; its errors name the file (and row and column).
struct FileFrame<'a> {
    path: &'a Path,
    frame: DataFrame,
}

impl<'a> FileFrame<'a> {
    /// The file as a frame (CSV or Parquet, by extension).
    fn read(path: &'a Path) -> Result<Self, MeasurementError> {
        let frame = read_frame(path).map_err(|reason| MeasurementError {
            file: path.to_path_buf(),
            row: None,
            column: None,
            reason,
        })?;
        Ok(Self { path, frame })
    }

    /// A measurement file: present, not empty, readable, with at least one data row.
    fn read_rows(path: &'a Path) -> Result<Self, MeasurementError> {
        let whole = |reason: &str| MeasurementError {
            file: path.to_path_buf(),
            row: None,
            column: None,
            reason: reason.into(),
        };
        if !path.is_file() {
            return Err(whole("the file does not exist"));
        }
        if std::fs::metadata(path).map(|m| m.len()).unwrap_or(0) == 0 {
            return Err(whole("the file is empty"));
        }
        let file = Self::read(path)?;
        if file.frame.height() == 0 {
            return Err(whole("the file has a header but no rows"));
        }
        Ok(file)
    }

    fn error(
        &self,
        row: Option<usize>,
        column: Option<&str>,
        reason: impl Into<String>,
    ) -> MeasurementError {
        MeasurementError {
            file: self.path.to_path_buf(),
            row,
            column: column.map(str::to_string),
            reason: reason.into(),
        }
    }

    /// A numeric column if present (a non-finite value is an error naming its row).
    fn optional(&self, name: &str) -> Result<Option<Vec<f64>>, MeasurementError> {
        let Ok(col) = self.frame.column(name) else {
            return Ok(None);
        };
        numeric(col, name)
            .map(Some)
            .map_err(|(row, reason)| self.error(row, Some(name), reason))
    }

    /// A numeric column that must be present (`missing`: the reason when it is not).
    fn required(&self, name: &str, missing: &str) -> Result<Vec<f64>, MeasurementError> {
        self.optional(name)?
            .ok_or_else(|| self.error(None, Some(name), missing))
    }
}

/// Reads a CSV (header row) or Parquet file into a frame.
fn read_frame(path: &Path) -> Result<DataFrame, String> {
    if !path.is_file() {
        return Err("the file does not exist".into());
    }
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    match ext.as_str() {
        "csv" => CsvReadOptions::default()
            .with_has_header(true)
            .with_infer_schema_length(None)
            .try_into_reader_with_file_path(Some(path.to_path_buf()))
            .and_then(|r| r.finish()),
        "parquet" => std::fs::File::open(path)
            .map_err(PolarsError::from)
            .and_then(|f| ParquetReader::new(f).finish()),
        _ => return Err(format!("unknown file type `.{ext}`: use .csv or .parquet")),
    }
    .map_err(|e| format!("cannot be read: {e}"))
}

/// A column as finite f64 values; the error gives the 1-based row where one is not.
fn numeric(col: &Column, name: &str) -> Result<Vec<f64>, (Option<usize>, String)> {
    let cast = col
        .cast(&DataType::Float64)
        .map_err(|e| (None, format!("not numeric: {e}")))?;
    let ca = cast
        .f64()
        .map_err(|e| (None, format!("not numeric: {e}")))?;
    let mut out = Vec::with_capacity(ca.len());
    for k in 0..ca.len() {
        match ca.get(k) {
            Some(v) if v.is_finite() => out.push(v),
            Some(v) => return Err((Some(k + 1), format!("non-finite value {v} in `{name}`"))),
            None => return Err((Some(k + 1), "missing or non-numeric value".into())),
        }
    }
    Ok(out)
}

/// The time column of a measurement file: strictly increasing (the first offending row named)
/// and from 0 on.
fn check_time_base(path: &Path, time_s: &[f64]) -> Result<(), MeasurementError> {
    let err = |row: usize, reason: String| MeasurementError {
        file: path.to_path_buf(),
        row: Some(row),
        column: Some("time_s".into()),
        reason,
    };
    for k in 1..time_s.len() {
        if time_s[k] <= time_s[k - 1] {
            return Err(err(
                k + 1,
                format!(
                    "time must increase strictly ({} after {})",
                    time_s[k],
                    time_s[k - 1]
                ),
            ));
        }
    }
    if time_s[0] < 0.0 {
        return Err(err(
            1,
            "time starts before 0 (0 is the start of the experiment)".into(),
        ));
    }
    Ok(())
}

/// Surface signals of a field string (`time_s, setpoint_rad_s, surface_torque_n_m,
/// surface_speed_rad_s`; one of the two channels may be missing), CSV or Parquet.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldMeasurement {
    /// Where it came from.
    pub file: PathBuf,
    /// t [s], strictly increasing, from 0 or later.
    pub time_s: Vec<f64>,
    /// The speed set point the drive followed [rad/s].
    pub setpoint_rad_s: Vec<f64>,
    /// Surface (drive) torque [N·m], if measured.
    pub surface_torque_n_m: Option<Vec<f64>>,
    /// Surface speed [rad/s], if measured.
    pub surface_speed_rad_s: Option<Vec<f64>>,
    /// Bit speed [rad/s], if the record has a downhole channel (not used by the estimators).
    pub bit_speed_rad_s: Option<Vec<f64>>,
}

impl FieldMeasurement {
    /// Reads and validates a field measurement; errors name the file, the row and the column.
    pub fn read(path: &Path) -> Result<Self, MeasurementError> {
        let file = FileFrame::read_rows(path)?;
        let time_s = file.required("time_s", REQUIRED)?;
        let setpoint_rad_s = file.required("setpoint_rad_s", REQUIRED)?;
        let surface_torque_n_m = file.optional("surface_torque_n_m")?;
        let surface_speed_rad_s = file.optional("surface_speed_rad_s")?;
        let bit_speed_rad_s = file.optional("bit_speed_rad_s")?;
        if surface_torque_n_m.is_none() && surface_speed_rad_s.is_none() {
            return Err(file.error(
                None,
                None,
                "neither `surface_torque_n_m` nor `surface_speed_rad_s` is present",
            ));
        }
        check_time_base(path, &time_s)?;
        Ok(Self {
            file: path.to_path_buf(),
            time_s,
            setpoint_rad_s,
            surface_torque_n_m,
            surface_speed_rad_s,
            bit_speed_rad_s,
        })
    }

    /// The set point as a program: the samples with the points that lie on the line through
    /// their neighbours (within 1e-9 rad/s) dropped, so ramps and holds are one phase each.
    pub fn setpoint_program(&self) -> crate::drillstring::setpoint::SetpointProgram {
        let (t, w) = (&self.time_s, &self.setpoint_rad_s);
        let mut points = vec![(t[0], w[0])];
        for k in 1..t.len() {
            let last = k + 1 == t.len();
            if !last {
                let (a, b) = (points[points.len() - 1], (t[k + 1], w[k + 1]));
                let on_line = a.1 + (b.1 - a.1) * (t[k] - a.0) / (b.0 - a.0);
                if (on_line - w[k]).abs() <= 1e-9 {
                    continue;
                }
            }
            points.push((t[k], w[k]));
        }
        crate::drillstring::setpoint::SetpointProgram { points }
    }
}
