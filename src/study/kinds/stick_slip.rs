//! Study kind `stick_slip`: a string's start-up from rest with a set-point ramp; the
//! stick-slip metrics over a window, the same with more elements and other integrators; the
//! surface signals as a record file (with the stated noise) and the time series.

use std::time::Instant;

use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

use super::field::exact_elastic_hz;
use super::stick_slip_reference;
use crate::drillstring::chain::StringChain;
use crate::drillstring::dynamics::StringDynamics;
use crate::drillstring::exact::TopCondition;
use crate::drillstring::setpoint::SetpointProgram;
use crate::drillstring::stick_slip::{metrics, StickSlipMetrics};
use crate::drillstring::DrillString;
use crate::error::{Error, NumericalError};
use crate::numerics::ode::{IntegrationStatus, IntegratorSettings, OdeMethod};
use crate::record::{ColumnData, Table};
use crate::study::output::{RecordItem, StudyOutput};
use crate::study::plant::string::string_schematic;
use crate::study::spec::StickSlipSpec;
use crate::study::Study;

struct StickSlipRun {
    label: String,
    elements: usize,
    method: OdeMethod,
    rtol: f64,
    wall_s: f64,
    steps: usize,
    rhs: usize,
    metrics: Option<StickSlipMetrics>,
    status: IntegrationStatus,
}

fn run_stick_slip(
    string: &DrillString,
    spec: &StickSlipSpec,
    elements: usize,
    (method, rtol, atol): (OdeMethod, f64, f64),
    label: &str,
) -> Result<(StickSlipRun, crate::drillstring::dynamics::StringTrajectory), Error> {
    let sim = &spec.simulation;
    let speed = sim
        .setpoint_rpm
        .map(|r| r * std::f64::consts::PI / 30.0)
        .unwrap_or(string.top_drive.setpoint_rad_s);
    let dynamics = StringDynamics::new(
        StringChain::new(string, elements)?,
        string.top_drive,
        string.wall_friction,
        SetpointProgram::ramp(speed, sim.ramp_s),
    )?;
    let settings = IntegratorSettings {
        rtol,
        atol,
        method,
        ..Default::default()
    };
    let start = Instant::now();
    let run = dynamics.simulate(None, sim.t_end_s, sim.sample_s, settings);
    let wall_s = start.elapsed().as_secs_f64();
    Ok((
        StickSlipRun {
            label: label.to_string(),
            elements,
            method,
            rtol,
            wall_s,
            steps: run.counters.steps,
            rhs: run.counters.rhs_evaluations,
            metrics: metrics(&run, sim.window_start_s, sim.stick_speed_rad_s),
            status: run.status.clone(),
        },
        run,
    ))
}

/// `stick_slip`: the start-up from rest with a set-point ramp; metrics over the window, the
/// same with twice the elements, other integrators; the surface signals as a measurement file
/// (with the stated noise) and the time series.
pub fn stick_slip(study: &Study, spec: &StickSlipSpec) -> Result<StudyOutput, Error> {
    let string = study.drill_string()?;
    let sim = &spec.simulation;
    let mut out = StudyOutput::default();
    let integrator = (sim.method, sim.rtol, sim.atol);
    let (main, traj) = run_stick_slip(string, spec, sim.elements, integrator, "main")?;
    let mut runs = vec![main];
    let mut doubled_traj = None;
    if let Some(n) = sim.convergence_elements.filter(|&n| n > 0) {
        let (run, t) = run_stick_slip(string, spec, n, integrator, "convergence")?;
        runs.push(run);
        doubled_traj = Some(t);
    }
    for (k, c) in sim.compare.iter().enumerate() {
        runs.push(
            run_stick_slip(
                string,
                spec,
                c.elements.unwrap_or(sim.elements),
                (
                    c.method,
                    c.rtol,
                    c.atol.unwrap_or(sim.atol * c.rtol / sim.rtol),
                ),
                &format!("compare_{}", k + 1),
            )?
            .0,
        );
    }
    for r in &runs {
        if let IntegrationStatus::Failed { time_s, reason } = &r.status {
            out.failures.push(format!(
                "{} run ({} elements, {:?}) stopped at {time_s:.3} s: {reason}",
                r.label, r.elements, r.method
            ));
        }
    }
    // the first natural periods the stick-slip period is compared with
    let (clamped, _) = exact_elastic_hz(string, TopCondition::Clamped, 1, 1e-12)?;
    let (free, _) = exact_elastic_hz(string, TopCondition::FreeWithTopDrive, 1, 1e-12)?;
    out.tables.push(metrics_table(&runs, clamped[0], free[0]));
    metric_notes(&runs, clamped[0], free[0], &mut out);
    if let (Some(a), Some(b)) = (runs[0].metrics, runs.get(1).and_then(|r| r.metrics)) {
        stick_slip_reference::mesh_check((runs[0].elements, &a), (runs[1].elements, &b), &mut out);
    }
    if let Some(reference) = &spec.reference {
        // the finest completed run of the main integrator
        let finest = match (&doubled_traj, runs.get(1)) {
            (Some(t), Some(r))
                if r.status == IntegrationStatus::Completed && r.elements > runs[0].elements =>
            {
                ("convergence", r.elements, t)
            }
            _ => ("main", runs[0].elements, &traj),
        };
        stick_slip_reference::reference_comparison(
            &study.path,
            reference,
            finest,
            sim.window_start_s,
            sim.stick_speed_rad_s,
            &mut out,
        )?;
    }
    surface_output(&runs, &traj, &mut out)?;
    out.record.push(string_schematic(string));
    out.counters.insert("steps".into(), runs[0].steps as u64);
    out.counters
        .insert("rhs_evaluations".into(), runs[0].rhs as u64);
    Ok(out)
}

/// The `stick_slip_metrics` table: one row per run, with the first natural periods.
fn metrics_table(runs: &[StickSlipRun], clamped_hz: f64, free_hz: f64) -> Table {
    let m = |r: &StickSlipRun, f: fn(&StickSlipMetrics) -> f64| r.metrics.as_ref().map(f);
    let col = |f: fn(&StickSlipMetrics) -> f64| {
        ColumnData::OptF64(runs.iter().map(|r| m(r, f)).collect())
    };
    Table::new("stick_slip_metrics")
        .with(
            "run",
            ColumnData::Str(runs.iter().map(|r| r.label.clone()).collect()),
        )
        .with(
            "elements",
            ColumnData::I64(runs.iter().map(|r| r.elements as i64).collect()),
        )
        .with(
            "method",
            ColumnData::Str(runs.iter().map(|r| r.method.name().to_string()).collect()),
        )
        .with(
            "rtol",
            ColumnData::F64(runs.iter().map(|r| r.rtol).collect()),
        )
        .with(
            "wall_s",
            ColumnData::F64(runs.iter().map(|r| r.wall_s).collect()),
        )
        .with(
            "steps",
            ColumnData::I64(runs.iter().map(|r| r.steps as i64).collect()),
        )
        .with(
            "rhs_evaluations",
            ColumnData::I64(runs.iter().map(|r| r.rhs as i64).collect()),
        )
        .with(
            "stick_slip",
            ColumnData::Bool(
                runs.iter()
                    .map(|r| r.metrics.is_some_and(|x| x.stick_slip))
                    .collect(),
            ),
        )
        .with("bit_speed_min_rad_s", col(|x| x.bit_speed_min_rad_s))
        .with("bit_speed_max_rad_s", col(|x| x.bit_speed_max_rad_s))
        .with(
            "surface_torque_mean_n_m",
            col(|x| x.surface_torque_mean_n_m),
        )
        .with(
            "surface_torque_peak_to_peak_n_m",
            col(|x| x.surface_torque_peak_to_peak_n_m),
        )
        .with("stick_fraction", col(|x| x.stick_fraction))
        .with("period_s", col(|x| x.period_s))
        .with(
            "first_period_clamped_s",
            ColumnData::F64(vec![1.0 / clamped_hz; runs.len()]),
        )
        .with(
            "first_period_free_s",
            ColumnData::F64(vec![1.0 / free_hz; runs.len()]),
        )
}

/// The metrics of the main run and the runs that land on another limit cycle, in words (the
/// change to the convergence run is the mesh check's note).
fn metric_notes(runs: &[StickSlipRun], clamped_hz: f64, free_hz: f64, out: &mut StudyOutput) {
    if let Some(x) = runs[0].metrics {
        out.notes.push(format!(
            "{} elements, {:?} rtol {:e}: {:.3} s wall, {} steps; stick-slip {}: bit speed {:.2} .. {:.2} rad/s, surface torque mean {:.0} N m, peak-to-peak {:.0} N m, stick fraction {:.3}, period {:.2} s (first natural period {:.2} s clamped, {:.2} s free top)",
            runs[0].elements, runs[0].method, runs[0].rtol, runs[0].wall_s, runs[0].steps,
            if x.stick_slip { "develops" } else { "does not develop" },
            x.bit_speed_min_rad_s, x.bit_speed_max_rad_s, x.surface_torque_mean_n_m,
            x.surface_torque_peak_to_peak_n_m, x.stick_fraction, x.period_s,
            1.0 / clamped_hz, 1.0 / free_hz
        ));
    }
    // a run that lands on another stick-slip cycle (the coarse chain has more than one)
    if let Some(p0) = runs[0].metrics.map(|x| x.period_s) {
        for r in &runs[1..] {
            if let Some(p) = r.metrics.map(|x| x.period_s) {
                if (p - p0).abs() > 0.05 * p0 {
                    out.notes.push(format!(
                        "{} run ({} elements, {:?} rtol {:e}) ends on another stick-slip cycle: period {p:.2} s against {p0:.2} s",
                        r.label, r.elements, r.method, r.rtol
                    ));
                }
            }
        }
    }
}

/// The surface signals as a record (the file format of the string inverse problems, with
/// the stated noise), the noise-free series, and their recording.
fn surface_output(
    runs: &[StickSlipRun],
    traj: &crate::drillstring::dynamics::StringTrajectory,
    out: &mut StudyOutput,
) -> Result<(), Error> {
    // surface signals: the measurement file format of the field inverse problems, with noise
    // σ_τ = 1 % of the window's mean torque, σ_ω = 0.05 rad/s (issue 16), seed 16
    let mean_tq = runs[0]
        .metrics
        .map(|x| x.surface_torque_mean_n_m)
        .unwrap_or(0.0)
        .abs();
    let mut rng = rand::rngs::StdRng::seed_from_u64(16);
    let noise = |s: f64| {
        Normal::new(0.0, s).map_err(|e| NumericalError::new("surface noise", e.to_string()))
    };
    let (nt, nw) = (noise(0.01 * mean_tq)?, noise(0.05)?);
    let torque_noisy: Vec<f64> = traj
        .surface_torque_n_m
        .iter()
        .map(|v| v + nt.sample(&mut rng))
        .collect();
    let speed_noisy: Vec<f64> = traj
        .surface_speed_rad_s
        .iter()
        .map(|v| v + nw.sample(&mut rng))
        .collect();
    out.tables.push(
        Table::new("surface_measurement")
            .with("time_s", ColumnData::F64(traj.times_s.clone()))
            .with(
                "setpoint_rad_s",
                ColumnData::F64(traj.setpoint_rad_s.clone()),
            )
            .with("surface_torque_n_m", ColumnData::F64(torque_noisy.clone()))
            .with("surface_speed_rad_s", ColumnData::F64(speed_noisy.clone())),
    );
    out.tables.push(
        Table::new("stick_slip_series")
            .with("time_s", ColumnData::F64(traj.times_s.clone()))
            .with(
                "setpoint_rad_s",
                ColumnData::F64(traj.setpoint_rad_s.clone()),
            )
            .with(
                "surface_torque_n_m",
                ColumnData::F64(traj.surface_torque_n_m.clone()),
            )
            .with(
                "surface_speed_rad_s",
                ColumnData::F64(traj.surface_speed_rad_s.clone()),
            )
            .with(
                "bit_speed_rad_s",
                ColumnData::F64(traj.bit_speed_rad_s.clone()),
            ),
    );
    for (entity, values) in [
        ("speed_rad_s/setpoint", &traj.setpoint_rad_s),
        ("speed_rad_s/surface", &traj.surface_speed_rad_s),
        ("speed_rad_s/bit", &traj.bit_speed_rad_s),
        ("speed_rad_s/surface_measured", &speed_noisy),
        ("surface_torque_n_m/simulated", &traj.surface_torque_n_m),
        ("surface_torque_n_m/measured", &torque_noisy),
    ] {
        out.record.push(RecordItem::SeriesByTime {
            entity: format!("signals/{entity}"),
            timeline: "time".into(),
            times_s: traj.times_s.clone(),
            values: values.clone(),
        });
    }
    Ok(())
}
