//! Column tables handed from the runner to the sinks, written with polars (Parquet + CSV).

use std::fs::File;
use std::path::Path;

use polars::prelude::*;

/// One column of a table.
#[derive(Debug, Clone, PartialEq)]
pub enum ColumnData {
    /// Floating-point values.
    F64(Vec<f64>),
    /// Floating-point values with gaps (written as nulls: "the paper has no value").
    OptF64(Vec<Option<f64>>),
    /// Integers.
    I64(Vec<i64>),
    /// Text.
    Str(Vec<String>),
    /// Booleans.
    Bool(Vec<bool>),
}

impl ColumnData {
    fn len(&self) -> usize {
        match self {
            ColumnData::F64(v) => v.len(),
            ColumnData::OptF64(v) => v.len(),
            ColumnData::I64(v) => v.len(),
            ColumnData::Str(v) => v.len(),
            ColumnData::Bool(v) => v.len(),
        }
    }
}

/// A named table of equal-length columns.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// File stem of the table (`tables/<name>.parquet`).
    pub name: String,
    /// (column name, data), in order.
    pub columns: Vec<(String, ColumnData)>,
}

impl Table {
    /// An empty table.
    pub fn new(name: impl Into<String>) -> Self {
        Self {
            name: name.into(),
            columns: Vec::new(),
        }
    }

    /// Adds a column (builder style).
    pub fn with(mut self, column: impl Into<String>, data: ColumnData) -> Self {
        self.columns.push((column.into(), data));
        self
    }

    /// Number of rows (0 for a table without columns).
    pub fn height(&self) -> usize {
        self.columns.first().map(|c| c.1.len()).unwrap_or(0)
    }

    /// The polars frame; fails if the columns differ in length.
    pub fn to_frame(&self) -> PolarsResult<DataFrame> {
        let height = self.height();
        let cols: Vec<Column> = self
            .columns
            .iter()
            .map(|(name, data)| {
                let name: PlSmallStr = name.as_str().into();
                match data {
                    ColumnData::F64(v) => Column::new(name, v),
                    ColumnData::OptF64(v) => Column::new(name, v),
                    ColumnData::I64(v) => Column::new(name, v),
                    ColumnData::Str(v) => Column::new(name, v),
                    ColumnData::Bool(v) => Column::new(name, v),
                }
            })
            .collect();
        DataFrame::new(height, cols)
    }

    /// Writes `<dir>/<name>.parquet` and `<dir>/<name>.csv`.
    pub fn write(&self, dir: &Path) -> PolarsResult<()> {
        write_frame(&mut self.to_frame()?, dir, &self.name)
    }
}

/// Writes a frame as `<dir>/<name>.parquet` and `<dir>/<name>.csv`.
pub fn write_frame(df: &mut DataFrame, dir: &Path, name: &str) -> PolarsResult<()> {
    let parquet = File::create(dir.join(format!("{name}.parquet")))?;
    ParquetWriter::new(parquet)
        .with_compression(ParquetCompression::Zstd(None))
        .finish(df)?;
    let csv = File::create(dir.join(format!("{name}.csv")))?;
    CsvWriter::new(csv).include_header(true).finish(df)?;
    Ok(())
}

/// Reads a Parquet table back (for tests and for reusing runs).
pub fn read_parquet(path: &Path) -> PolarsResult<DataFrame> {
    ParquetReader::new(File::open(path)?).finish()
}
