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
    ///
    /// Logged from rerun's blueprint archetypes rather than its high-level views, because
    /// those cannot set a view's time axis: without one, the viewer falls back to a window of
    /// ±30 s (or ±1000 steps) around the time cursor on anything longer than 60 s (2000
    /// steps), so a 120 s run opened on its last minute. Every time-series view here opens on
    /// its whole timeline.
    pub fn blueprint(&self, layout: &Layout) -> RrResult<()> {
        use rerun::external::re_log_types::BlueprintActivationCommand;
        use rerun::external::re_sdk_types::blueprint::archetypes::{
            TimeAxis, TimePanelBlueprint, ViewportBlueprint,
        };
        use rerun::external::re_sdk_types::blueprint::components::{
            ContainerKind, LinkAxis, RootContainer, TimelineName,
        };
        let app = self
            .stream
            .store_info()
            .map(|info| info.application_id().clone())
            .unwrap_or_else(|| "drillprobe".into());
        let (bp, storage) = RecordingStreamBuilder::new(app)
            .recording_id(rerun::external::re_log_types::RecordingId::random())
            .blueprint()
            .memory()?;
        // the viewer identifies blueprint data by this timeline
        bp.set_time_sequence("blueprint", 0);
        let mut ids = BlueprintIds::default();

        let mut tabs = Vec::new();
        for (name, views) in layout.tabs.iter().filter(|t| !t.1.is_empty()) {
            // geometry as a strip across the top, the plots in a grid below
            let (geometry, plots): (Vec<&ViewSpec>, Vec<&ViewSpec>) =
                views.iter().partition(|v| v.kind == ViewKind::Spatial2D);
            let cols = (plots.len() as f64).sqrt().ceil().max(1.0) as u32;
            let plot_paths = log_views(&bp, &mut ids, plots)?;
            let grid = log_container(
                &bp,
                &mut ids,
                ContainerSpec {
                    kind: ContainerKind::Grid,
                    name: geometry.is_empty().then_some(name.as_str()),
                    contents: plot_paths,
                    grid_columns: Some(cols),
                    ..ContainerSpec::default()
                },
            )?
            .0;
            let tab = if geometry.is_empty() {
                grid
            } else {
                let strip_paths = log_views(&bp, &mut ids, geometry)?;
                let strip = log_container(
                    &bp,
                    &mut ids,
                    ContainerSpec {
                        kind: ContainerKind::Horizontal,
                        contents: strip_paths,
                        ..ContainerSpec::default()
                    },
                )?
                .0;
                log_container(
                    &bp,
                    &mut ids,
                    ContainerSpec {
                        kind: ContainerKind::Vertical,
                        name: Some(name.as_str()),
                        contents: vec![strip, grid],
                        row_shares: Some(vec![1.0, 3.0]),
                        ..ContainerSpec::default()
                    },
                )?
                .0
            };
            tabs.push(tab);
        }
        let main = log_container(
            &bp,
            &mut ids,
            ContainerSpec {
                kind: ContainerKind::Tabs,
                contents: tabs,
                ..ContainerSpec::default()
            },
        )?;
        let root = if layout.side.is_empty() {
            main
        } else {
            let side_paths = log_views(&bp, &mut ids, &layout.side)?;
            let side = log_container(
                &bp,
                &mut ids,
                ContainerSpec {
                    kind: ContainerKind::Vertical,
                    contents: side_paths,
                    ..ContainerSpec::default()
                },
            )?
            .0;
            log_container(
                &bp,
                &mut ids,
                ContainerSpec {
                    kind: ContainerKind::Horizontal,
                    contents: vec![main.0, side],
                    column_shares: Some(vec![3.0, 1.0]),
                    ..ContainerSpec::default()
                },
            )?
        };
        bp.log(
            "viewport",
            &ViewportBlueprint::new().with_root_container(RootContainer(root.1)),
        )?;
        if let Some(t) = &layout.timeline {
            bp.log(
                "time_panel",
                &TimePanelBlueprint::new().with_timeline(TimelineName(t.as_str().into())),
            )?;
        }
        // every time-series view on its whole timeline
        for path in &ids.time_series_views {
            bp.log(
                format!("{path}/TimeAxis"),
                &TimeAxis::new()
                    .with_link(LinkAxis::Independent)
                    .with_view_range(
                        rerun::external::re_sdk_types::datatypes::TimeRange::EVERYTHING,
                    ),
            )?;
        }
        bp.flush_blocking()?;
        let msgs = storage.take();
        let blueprint_id = msgs
            .first()
            .map(|m| m.store_id().clone())
            .ok_or("the blueprint stream wrote no message")?;
        self.stream.send_blueprint(
            msgs,
            BlueprintActivationCommand {
                blueprint_id,
                make_active: true,
                make_default: true,
            },
        );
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

    /// A scalar series drawn as points (markers, no line between them) against an integer
    /// timeline: `values[i]` at step `index[i]` (several points may share a step).
    pub fn points_by_index(
        &self,
        entity: &str,
        name: &str,
        marker: rerun::components::MarkerShape,
        timeline: &str,
        index: &[i64],
        values: &[f64],
    ) -> RrResult<()> {
        self.stream.log_static(
            entity,
            &rerun::SeriesPoints::new()
                .with_names([name])
                .with_markers([marker])
                .with_marker_sizes([4.0]),
        )?;
        self.series_by_index(entity, timeline, index, values)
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

/// Ids of the blueprint's containers and views: UUIDs made from a counter (the viewer parses
/// `container/<uuid>` and `view/<uuid>`), so a recording's blueprint is reproducible.
#[derive(Default)]
struct BlueprintIds {
    next: u64,
    time_series_views: Vec<String>,
}

impl BlueprintIds {
    /// The next id, as the datatype and as the hyphenated text of an RFC 4122 version-4 UUID.
    fn next(&mut self) -> (rerun::external::re_sdk_types::datatypes::Uuid, String) {
        self.next += 1;
        let mut bytes = [0u8; 16];
        bytes[..8].copy_from_slice(&0x6472_696c_6c70_726fu64.to_be_bytes()); // "drillpro"
        bytes[8..].copy_from_slice(&self.next.to_be_bytes());
        bytes[6] = 0x40 | (bytes[6] & 0x0f);
        bytes[8] = 0x80 | (bytes[8] & 0x3f);
        let h: String = bytes.iter().map(|b| format!("{b:02x}")).collect();
        let text = format!(
            "{}-{}-{}-{}-{}",
            &h[0..8],
            &h[8..12],
            &h[12..16],
            &h[16..20],
            &h[20..32]
        );
        (
            rerun::external::re_sdk_types::datatypes::Uuid { bytes },
            text,
        )
    }
}

#[derive(Default)]
struct ContainerSpec<'a> {
    kind: rerun::external::re_sdk_types::blueprint::components::ContainerKind,
    name: Option<&'a str>,
    contents: Vec<String>,
    column_shares: Option<Vec<f32>>,
    row_shares: Option<Vec<f32>>,
    grid_columns: Option<u32>,
}

/// Logs a container (`container/<id>`, rerun's `ContainerBlueprint`); returns its path.
fn log_container(
    bp: &RecordingStream,
    ids: &mut BlueprintIds,
    spec: ContainerSpec<'_>,
) -> RrResult<(String, rerun::external::re_sdk_types::datatypes::Uuid)> {
    use rerun::external::re_sdk_types::blueprint::archetypes::ContainerBlueprint;
    use rerun::external::re_sdk_types::blueprint::components::{
        ColumnShare, GridColumns, IncludedContent, RowShare,
    };
    let mut arch = ContainerBlueprint::new(spec.kind).with_contents(
        spec.contents
            .iter()
            .map(|p| IncludedContent(p.as_str().into())),
    );
    if let Some(name) = spec.name {
        arch = arch.with_display_name(rerun::components::Name(name.into()));
    }
    if let Some(shares) = spec.column_shares {
        arch = arch.with_col_shares(shares.into_iter().map(|s| ColumnShare(s.into())));
    }
    if let Some(shares) = spec.row_shares {
        arch = arch.with_row_shares(shares.into_iter().map(|s| RowShare(s.into())));
    }
    if let Some(cols) = spec.grid_columns {
        arch = arch.with_grid_columns(GridColumns(cols.into()));
    }
    let (uuid, id) = ids.next();
    let path = format!("container/{id}");
    bp.log(path.as_str(), &arch)?;
    Ok((path, uuid))
}

/// Logs views in order; returns their paths.
fn log_views<'v>(
    bp: &RecordingStream,
    ids: &mut BlueprintIds,
    views: impl IntoIterator<Item = &'v ViewSpec>,
) -> RrResult<Vec<String>> {
    views.into_iter().map(|v| log_view(bp, ids, v)).collect()
}

/// Logs a view (`view/<id>`: rerun's `ViewBlueprint` and `ViewContents`); returns its path.
fn log_view(bp: &RecordingStream, ids: &mut BlueprintIds, v: &ViewSpec) -> RrResult<String> {
    use rerun::external::re_sdk_types::blueprint::archetypes::{ViewBlueprint, ViewContents};
    use rerun::external::re_sdk_types::blueprint::components::{QueryExpression, ViewClass};
    let class = match v.kind {
        ViewKind::TimeSeries => "TimeSeries",
        ViewKind::BarChart => "BarChart",
        ViewKind::Text => "TextDocument",
        ViewKind::Spatial2D => "2D",
    };
    let (_, id) = ids.next();
    let path = format!("view/{id}");
    bp.log(
        format!("{path}/ViewContents"),
        &ViewContents::new(
            v.contents
                .iter()
                .map(|q| QueryExpression(q.as_str().into())),
        ),
    )?;
    bp.log(
        path.as_str(),
        &ViewBlueprint::new(ViewClass(class.into()))
            .with_display_name(rerun::components::Name(v.name.as_str().into()))
            .with_space_origin("/"),
    )?;
    if v.kind == ViewKind::TimeSeries {
        ids.time_series_views.push(path.clone());
    }
    Ok(path)
}
