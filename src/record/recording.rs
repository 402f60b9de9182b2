//! The rerun sink: a `.rrd` file per run, written with the rerun SDK (no viewer).

use std::path::Path;

use rerun::{RecordingStream, RecordingStreamBuilder};

/// The rerun version the recordings are written with (the viewer must match).
pub const RERUN_VERSION: &str = "0.36.3";

/// A rerun recording saved to a file.
pub struct Recording {
    stream: RecordingStream,
}

type RrResult<T> = Result<T, Box<dyn std::error::Error + Send + Sync>>;

impl Recording {
    /// Opens `path` for writing: application `drillprobe`, recording named after the study.
    pub fn create(path: &Path, study: &str) -> RrResult<Self> {
        let stream = RecordingStreamBuilder::new("drillprobe")
            .recording_name(study)
            .save(path)?;
        Ok(Self { stream })
    }

    /// A Markdown document (parameters, notes).
    pub fn markdown(&self, entity: &str, text: &str) -> RrResult<()> {
        self.stream
            .log_static(entity, &rerun::TextDocument::from_markdown(text))?;
        Ok(())
    }

    /// A curve y(x) as a static 2-D line strip with a label.
    pub fn curve(&self, entity: &str, label: &str, xs: &[f64], ys: &[f64]) -> RrResult<()> {
        let pts: Vec<[f32; 2]> = xs
            .iter()
            .zip(ys)
            .map(|(x, y)| [*x as f32, *y as f32])
            .collect();
        self.stream.log_static(
            entity,
            &rerun::LineStrips2D::new([pts]).with_labels([label]),
        )?;
        Ok(())
    }

    /// A bar chart of values (e.g. frequencies per mode).
    pub fn bars(&self, entity: &str, values: &[f64]) -> RrResult<()> {
        self.stream
            .log_static(entity, &rerun::BarChart::new(values.to_vec()))?;
        Ok(())
    }

    /// A scalar series against an integer timeline (column-oriented, one call).
    pub fn series_by_index(
        &self,
        entity: &str,
        timeline: &str,
        index: &[i64],
        values: &[f64],
    ) -> RrResult<()> {
        self.stream.send_columns(
            entity,
            [rerun::TimeColumn::new_sequence(
                rerun::TimelineName::try_new(timeline)?,
                index.iter().copied(),
            )],
            rerun::Scalars::new(values.iter().copied()).columns_of_unit_batches()?,
        )?;
        Ok(())
    }

    /// A scalar series against time in seconds (column-oriented, one call).
    pub fn series_by_time(
        &self,
        entity: &str,
        timeline: &str,
        times_s: &[f64],
        values: &[f64],
    ) -> RrResult<()> {
        self.stream.send_columns(
            entity,
            [rerun::TimeColumn::new_duration_secs(
                rerun::TimelineName::try_new(timeline)?,
                times_s.iter().copied(),
            )],
            rerun::Scalars::new(values.iter().copied()).columns_of_unit_batches()?,
        )?;
        Ok(())
    }

    /// Flushes everything to disk.
    pub fn finish(self) -> RrResult<()> {
        self.stream.flush_blocking()?;
        Ok(())
    }
}
