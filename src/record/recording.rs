//! The rerun sink: a `.rrd` file per run, written with the rerun SDK (no viewer).

use std::path::Path;

use rerun::{RecordingStream, RecordingStreamBuilder};

use super::layout::{Layout, ViewKind, ViewSpec};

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

    /// A curve y(x): a named scalar series on the sequence timeline `timeline` whose steps are
    /// x × `steps_per_unit` (the viewer draws it as a plot with axes; points that round to one
    /// step keep the first).
    pub fn curve(
        &self,
        entity: &str,
        label: &str,
        timeline: &str,
        steps_per_unit: f64,
        xs: &[f64],
        ys: &[f64],
    ) -> RrResult<()> {
        let mut steps: Vec<i64> = Vec::with_capacity(xs.len());
        let mut values: Vec<f64> = Vec::with_capacity(xs.len());
        let mut pairs: Vec<(i64, f64)> = xs
            .iter()
            .zip(ys)
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .map(|(x, y)| ((x * steps_per_unit).round() as i64, *y))
            .collect();
        pairs.sort_by_key(|p| p.0);
        for (k, v) in pairs {
            if steps.last() != Some(&k) {
                steps.push(k);
                values.push(v);
            }
        }
        self.name_series(entity, label)?;
        self.series_by_index(entity, timeline, &steps, &values)
    }

    /// Labelled 2-D line strips and points (static).
    pub fn shapes(
        &self,
        entity: &str,
        strips: &[(Vec<[f64; 2]>, String, [u8; 3])],
        points: &[([f64; 2], String, [u8; 3], f64)],
    ) -> RrResult<()> {
        let f = |p: &[f64; 2]| [p[0] as f32, p[1] as f32];
        if !strips.is_empty() {
            self.stream.log_static(
                format!("{entity}/lines"),
                &rerun::LineStrips2D::new(
                    strips.iter().map(|s| s.0.iter().map(f).collect::<Vec<_>>()),
                )
                .with_labels(strips.iter().map(|s| s.1.clone()))
                .with_colors(
                    strips
                        .iter()
                        .map(|s| rerun::Color::from_rgb(s.2[0], s.2[1], s.2[2])),
                )
                .with_show_labels(true),
            )?;
        }
        if !points.is_empty() {
            self.stream.log_static(
                format!("{entity}/points"),
                &rerun::Points2D::new(points.iter().map(|p| f(&p.0)))
                    .with_labels(points.iter().map(|p| p.1.clone()))
                    .with_colors(
                        points
                            .iter()
                            .map(|p| rerun::Color::from_rgb(p.2[0], p.2[1], p.2[2])),
                    )
                    .with_radii(points.iter().map(|p| p.3 as f32))
                    .with_show_labels(true),
            )?;
        }
        Ok(())
    }

    /// The legend name of a series (static).
    pub fn name_series(&self, entity: &str, name: &str) -> RrResult<()> {
        self.stream
            .log_static(entity, &rerun::SeriesLines::new().with_names([name]))?;
        Ok(())
    }

    /// Sends `layout` as the recording's blueprint, active and default on open.
    pub fn blueprint(&self, layout: &Layout) -> RrResult<()> {
        use rerun::blueprint::{
            Blueprint, BlueprintActivation, ContainerLike, Grid, Horizontal, Tabs, TimePanel,
            Vertical,
        };
        fn view(v: &ViewSpec) -> ContainerLike {
            use rerun::blueprint::{BarChartView, Spatial2DView, TextDocumentView, TimeSeriesView};
            let c = v.contents.clone();
            match v.kind {
                ViewKind::TimeSeries => TimeSeriesView::new(&v.name).with_contents(c).into(),
                ViewKind::BarChart => BarChartView::new(&v.name).with_contents(c).into(),
                ViewKind::Text => TextDocumentView::new(&v.name).with_contents(c).into(),
                ViewKind::Spatial2D => Spatial2DView::new(&v.name).with_contents(c).into(),
            }
        }
        let tabs: Vec<ContainerLike> = layout
            .tabs
            .iter()
            .filter(|t| !t.1.is_empty())
            .map(|(name, views)| {
                // geometry as a strip across the top, the plots in a grid below
                let (geometry, plots): (Vec<&ViewSpec>, Vec<&ViewSpec>) =
                    views.iter().partition(|v| v.kind == ViewKind::Spatial2D);
                let cols = (plots.len() as f64).sqrt().ceil().max(1.0) as u32;
                let grid = Grid::new(plots.into_iter().map(view)).with_grid_columns(cols);
                if geometry.is_empty() {
                    grid.with_name(name).into()
                } else {
                    Vertical::new([
                        Horizontal::new(geometry.into_iter().map(view)).into(),
                        grid.into(),
                    ])
                    .with_row_shares([1.0, 3.0])
                    .with_name(name)
                    .into()
                }
            })
            .collect();
        let main: ContainerLike = Tabs::new(tabs).into();
        let root: ContainerLike = if layout.side.is_empty() {
            main
        } else {
            Horizontal::new([main, Vertical::new(layout.side.iter().map(view)).into()])
                .with_column_shares([3.0, 1.0])
                .into()
        };
        let mut bp = Blueprint::new(root);
        if let Some(t) = &layout.timeline {
            bp = bp.with_time_panel(TimePanel::new().with_timeline(t.as_str()));
        }
        bp.send(
            &self.stream,
            BlueprintActivation {
                make_active: true,
                make_default: true,
            },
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
