//! The `stick_slip` kind's checks: the mesh check (the main run against twice its elements)
//! and the cross-check against another implementation's run of the same conventions
//! (`[reference]`): metrics and time series.

use crate::drillstring::dynamics::StringTrajectory;
use crate::drillstring::stick_slip::{metrics, StickSlipMetrics};
use crate::error::Error;
use crate::input::resolve_relative;
use crate::measurement::FieldMeasurement;
use crate::numerics::ode::{IntegrationStatus, IntegratorCounters};
use crate::record::{ColumnData, Table};
use crate::study::output::{RecordItem, StudyOutput};
use crate::study::spec::field_kinds::StickSlipReference;

/// Relative change below which a doubled mesh counts as converged (and the stick fraction's
/// absolute change).
pub const MESH_TOLERANCE: f64 = 0.01;

/// The metrics compared, with their accessor.
const METRICS: [(&str, fn(&StickSlipMetrics) -> f64); 5] = [
    ("period_s", |m| m.period_s),
    ("bit_speed_max_rad_s", |m| m.bit_speed_max_rad_s),
    ("surface_torque_mean_n_m", |m| m.surface_torque_mean_n_m),
    ("surface_torque_peak_to_peak_n_m", |m| {
        m.surface_torque_peak_to_peak_n_m
    }),
    ("stick_fraction", |m| m.stick_fraction),
];

/// The change of a metric from `a` to `b`: relative, except the stick fraction's (absolute).
fn change(name: &str, a: f64, b: f64) -> f64 {
    if name == "stick_fraction" {
        b - a
    } else {
        (b - a) / a.abs().max(1e-300)
    }
}

/// The `mesh_check` table: each metric on the main mesh and on twice its elements, the change
/// and whether it is below [`MESH_TOLERANCE`]; a note says whether the mesh is converged.
pub fn mesh_check(
    main: (usize, &StickSlipMetrics),
    doubled: (usize, &StickSlipMetrics),
    out: &mut StudyOutput,
) {
    let rows: Vec<(&str, f64, f64, f64)> = METRICS
        .iter()
        .map(|(name, f)| {
            let (a, b) = (f(main.1), f(doubled.1));
            (*name, a, b, change(name, a, b))
        })
        .collect();
    let ok: Vec<bool> = rows.iter().map(|r| r.3.abs() < MESH_TOLERANCE).collect();
    let changes = rows
        .iter()
        .map(|r| {
            if r.0 == "stick_fraction" {
                format!("{} {:+.3} (absolute)", r.0, r.3)
            } else {
                format!("{} {:+.2} %", r.0, 100.0 * r.3)
            }
        })
        .collect::<Vec<_>>()
        .join(", ");
    out.notes.push(if ok.iter().all(|k| *k) {
        format!(
            "mesh check: {} -> {} elements: {changes}; every metric within {} % (stick fraction {} absolute): converged",
            main.0, doubled.0, 100.0 * MESH_TOLERANCE, MESH_TOLERANCE
        )
    } else {
        format!(
            "mesh check FAILED: {} -> {} elements: {changes}; limit {} % (stick fraction {} absolute): the main mesh is not converged",
            main.0, doubled.0, 100.0 * MESH_TOLERANCE, MESH_TOLERANCE
        )
    });
    out.tables.push(
        Table::new("mesh_check")
            .with(
                "metric",
                ColumnData::Str(rows.iter().map(|r| r.0.to_string()).collect()),
            )
            .with("elements", ColumnData::I64(vec![main.0 as i64; rows.len()]))
            .with("value", ColumnData::F64(rows.iter().map(|r| r.1).collect()))
            .with(
                "doubled_elements",
                ColumnData::I64(vec![doubled.0 as i64; rows.len()]),
            )
            .with(
                "doubled_value",
                ColumnData::F64(rows.iter().map(|r| r.2).collect()),
            )
            .with(
                "change",
                ColumnData::F64(rows.iter().map(|r| r.3).collect()),
            )
            .with("converged", ColumnData::Bool(ok)),
    );
}

/// Linear interpolation of (t, v) at `at` (t increasing; clamped at the ends).
fn interpolate(t: &[f64], v: &[f64], at: f64) -> f64 {
    let k = t.partition_point(|x| *x <= at);
    if k == 0 {
        return v[0];
    }
    if k >= t.len() {
        return v[v.len() - 1];
    }
    let w = (at - t[k - 1]) / (t[k] - t[k - 1]);
    v[k - 1] + w * (v[k] - v[k - 1])
}

/// The cross-check: the reference's signals read, its metrics recomputed with this code's
/// definitions (so a difference of definition shows apart from one of physics), the finest
/// run's metrics against the reported ones within the stated tolerances (`reference_comparison`),
/// rms differences of the time series over the stated windows (`reference_series_difference`),
/// and the reference's signals in the recording beside the run's.
#[allow(clippy::too_many_arguments)]
pub fn reference_comparison(
    study_file: &std::path::Path,
    reference: &StickSlipReference,
    finest: (&str, usize, &StringTrajectory),
    window_start_s: f64,
    stick_speed_rad_s: f64,
    out: &mut StudyOutput,
) -> Result<(), Error> {
    let path = resolve_relative(study_file, &reference.file);
    let record = FieldMeasurement::read(&path).map_err(|e| Error::Run(e.to_string()))?;
    let missing = |c: &str| {
        Error::Run(format!(
            "reference file {}: no column `{c}` (the cross-check compares it)",
            path.display()
        ))
    };
    let torque = record
        .surface_torque_n_m
        .clone()
        .ok_or_else(|| missing("surface_torque_n_m"))?;
    let speed = record
        .surface_speed_rad_s
        .clone()
        .ok_or_else(|| missing("surface_speed_rad_s"))?;
    let bit = record
        .bit_speed_rad_s
        .clone()
        .ok_or_else(|| missing("bit_speed_rad_s"))?;
    let as_run = StringTrajectory {
        times_s: record.time_s.clone(),
        setpoint_rad_s: record.setpoint_rad_s.clone(),
        surface_torque_n_m: torque.clone(),
        surface_speed_rad_s: speed.clone(),
        bit_speed_rad_s: bit.clone(),
        states: vec![],
        counters: IntegratorCounters::default(),
        status: IntegrationStatus::Completed,
    };
    let recomputed = metrics(&as_run, window_start_s, stick_speed_rad_s)
        .ok_or_else(|| Error::Run("the reference has no samples in the window".into()))?;
    let ours = metrics(finest.2, window_start_s, stick_speed_rad_s)
        .ok_or_else(|| Error::Run("the finest run has no samples in the window".into()))?;
    let r = &reference.metrics;
    let t = &reference.tolerance;
    let reported = [
        r.period_s,
        r.bit_speed_max_rad_s,
        r.surface_torque_mean_n_m,
        r.surface_torque_peak_to_peak_n_m,
        r.stick_fraction,
    ];
    let tolerance = [
        t.period,
        t.bit_speed_max,
        t.surface_torque_mean,
        t.surface_torque_peak_to_peak,
        t.stick_fraction_absolute,
    ];
    let mut rows = Vec::new();
    for (k, (name, f)) in METRICS.iter().enumerate() {
        let d = change(name, reported[k], f(&ours));
        rows.push((
            *name,
            f(&ours),
            reported[k],
            f(&recomputed),
            d,
            tolerance[k],
            d.abs() <= tolerance[k],
        ));
    }
    let failed: Vec<String> = rows
        .iter()
        .filter(|r| !r.6)
        .map(|r| format!("{} {:+.2} % (limit {} %)", r.0, 100.0 * r.4, 100.0 * r.5))
        .collect();
    out.notes.push(format!(
        "cross-check against {} ({} run, {} elements): {}",
        reference.source,
        finest.0,
        finest.1,
        if failed.is_empty() {
            "every metric within its tolerance".to_string()
        } else {
            format!("OUTSIDE tolerance: {}", failed.join(", "))
        }
    ));
    out.tables.push(
        Table::new("reference_comparison")
            .with(
                "metric",
                ColumnData::Str(rows.iter().map(|r| r.0.to_string()).collect()),
            )
            .with(
                "drillprobe",
                ColumnData::F64(rows.iter().map(|r| r.1).collect()),
            )
            .with(
                "reference_reported",
                ColumnData::F64(rows.iter().map(|r| r.2).collect()),
            )
            .with(
                "reference_recomputed",
                ColumnData::F64(rows.iter().map(|r| r.3).collect()),
            )
            .with(
                "difference",
                ColumnData::F64(rows.iter().map(|r| r.4).collect()),
            )
            .with(
                "tolerance",
                ColumnData::F64(rows.iter().map(|r| r.5).collect()),
            )
            .with(
                "within",
                ColumnData::Bool(rows.iter().map(|r| r.6).collect()),
            ),
    );
    series_difference(
        reference,
        finest.2,
        &record.time_s,
        [&torque, &speed, &bit],
        out,
    );
    for (entity, values) in [
        ("surface_torque_n_m/reference", &torque),
        ("speed_rad_s/surface_reference", &speed),
        ("speed_rad_s/bit_reference", &bit),
    ] {
        out.record.push(RecordItem::SeriesByTime {
            entity: format!("signals/{entity}"),
            timeline: "time".into(),
            times_s: record.time_s.clone(),
            values: values.clone(),
        });
    }
    Ok(())
}

/// rms differences (run interpolated at the reference's times) per channel and window.
fn series_difference(
    reference: &StickSlipReference,
    run: &StringTrajectory,
    times: &[f64],
    channels: [&Vec<f64>; 3],
    out: &mut StudyOutput,
) {
    let names = [
        "surface_torque_n_m",
        "surface_speed_rad_s",
        "bit_speed_rad_s",
    ];
    let ours = [
        &run.surface_torque_n_m,
        &run.surface_speed_rad_s,
        &run.bit_speed_rad_s,
    ];
    let t_end = run.times_s.last().copied().unwrap_or(0.0);
    let mut table = (vec![], vec![], vec![], vec![], vec![], vec![]);
    for w in &reference.series_windows_s {
        for c in 0..3 {
            let idx: Vec<usize> = (0..times.len())
                .filter(|&k| times[k] >= w[0] && times[k] <= w[1] && times[k] <= t_end)
                .collect();
            if idx.is_empty() {
                continue;
            }
            let diff: Vec<f64> = idx
                .iter()
                .map(|&k| interpolate(&run.times_s, ours[c], times[k]) - channels[c][k])
                .collect();
            let rms = (diff.iter().map(|d| d * d).sum::<f64>() / diff.len() as f64).sqrt();
            let mean = idx.iter().map(|&k| channels[c][k]).sum::<f64>() / idx.len() as f64;
            let scale = (idx
                .iter()
                .map(|&k| (channels[c][k] - mean).powi(2))
                .sum::<f64>()
                / idx.len() as f64)
                .sqrt();
            table.0.push(names[c].to_string());
            table.1.push(w[0]);
            table.2.push(w[1]);
            table.3.push(rms);
            table.4.push(scale);
            table
                .5
                .push(if scale > 0.0 { rms / scale } else { f64::NAN });
        }
    }
    out.tables.push(
        Table::new("reference_series_difference")
            .with("channel", ColumnData::Str(table.0))
            .with("window_start_s", ColumnData::F64(table.1))
            .with("window_end_s", ColumnData::F64(table.2))
            .with("rms_difference", ColumnData::F64(table.3))
            .with("reference_std", ColumnData::F64(table.4))
            .with("relative_rms", ColumnData::F64(table.5)),
    );
}
