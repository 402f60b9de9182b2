//! Study kinds of field strings (issue 16): `string_frequencies`, `string_depth_sweep`,
//! `stick_slip`. Spec in, library calls, tables and recording items out; no files here.

use std::time::Instant;

use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

use crate::drillstring::chain::StringChain;
use crate::drillstring::dynamics::{frequency_and_damping, StringDynamics};
use crate::drillstring::exact::{ExactString, TopCondition};
use crate::drillstring::record::BhaConvention;
use crate::drillstring::setpoint::SetpointProgram;
use crate::drillstring::stick_slip::{metrics, StickSlipMetrics};
use crate::drillstring::DrillString;
use crate::error::{Error, NumericalError};
use crate::numerics::ode::{IntegrationStatus, IntegratorSettings, OdeMethod};
use crate::record::{ColumnData, Table};
use crate::study::output::{RecordItem, StudyOutput, XAxis};
use crate::study::plant::string::string_schematic;
use crate::study::spec::{StickSlipSpec, StringDepthSweepSpec, StringFrequenciesSpec};
use crate::study::{Study, Subject};

const TOPS: [(TopCondition, &str); 2] = [
    (TopCondition::FreeWithTopDrive, "free_top_drive"),
    (TopCondition::Clamped, "clamped"),
];

/// The first `modes` elastic frequencies [Hz] of a string.
fn exact_elastic_hz(
    string: &DrillString,
    top: TopCondition,
    modes: usize,
    rel_tol: f64,
) -> Result<(Vec<f64>, u64), Error> {
    let exact = ExactString::new(string, top)?;
    let rigid = usize::from(exact.has_rigid_mode());
    let s = exact.first_frequencies(modes + rigid, rel_tol)?;
    if !s.problems.is_empty() {
        return Err(Error::Numerical(NumericalError::new(
            "exact string frequencies",
            s.problems.join("; "),
        )));
    }
    Ok((s.elastic_frequencies_hz(), s.counters.count_evaluations))
}

/// The oscillating closed-loop modes (Im > 0), lowest first: (frequency [Hz], damping ratio).
fn closed_loop_modes(
    string: &DrillString,
    elements: usize,
    speed_rad_s: f64,
    with_friction: bool,
) -> Result<Vec<(f64, f64)>, Error> {
    let mut s = string.clone();
    if !with_friction {
        s.wall_friction.static_coefficient = 0.0;
        s.tight_spots.clear();
    }
    let dynamics = StringDynamics::new(
        StringChain::new(&s, elements)?,
        s.top_drive,
        s.wall_friction,
        SetpointProgram::constant(speed_rad_s),
    )?;
    Ok(dynamics
        .linearized_eigenvalues(speed_rad_s)?
        .into_iter()
        .filter(|z| z.im > 1e-9)
        .map(frequency_and_damping)
        .collect())
}

/// `string_frequencies`: exact (both BHA conventions where the file has both), FE-chain
/// convergence and closed-loop linearized modes.
pub fn string_frequencies(
    study: &Study,
    spec: &StringFrequenciesSpec,
) -> Result<StudyOutput, Error> {
    let string = study.drill_string()?;
    let f = &spec.frequencies;
    let mut out = StudyOutput::default();
    let convention_name = |c: BhaConvention| match c {
        BhaConvention::Sections => "sections",
        BhaConvention::UniformCollar => "uniform_collar",
    };
    let mut conventions = vec![(spec.string.bha, string.clone())];
    if let Subject::String {
        record, document, ..
    } = &study.subject
    {
        let other = match spec.string.bha {
            BhaConvention::Sections => BhaConvention::UniformCollar,
            BhaConvention::UniformCollar => BhaConvention::Sections,
        };
        if other == BhaConvention::Sections || record.uniform_collar.is_some() {
            conventions.push((
                other,
                record.build(document, other, spec.string.measured_depth_m)?,
            ));
        }
    }
    let (mut conv, mut top_col, mut mode_col, mut hz, mut period, mut counts) =
        (vec![], vec![], vec![], vec![], vec![], vec![]);
    let mut exact_of_study = Vec::new();
    for (c, s) in &conventions {
        for (top, name) in TOPS {
            let (freqs, count) = exact_elastic_hz(s, top, f.modes, f.relative_tolerance)?;
            for (j, fr) in freqs.iter().enumerate() {
                conv.push(convention_name(*c).to_string());
                top_col.push(name.to_string());
                mode_col.push(j as i64 + 1);
                hz.push(*fr);
                period.push(1.0 / fr);
                counts.push(count as i64);
            }
            out.notes.push(format!(
                "{} BHA, {name}: first frequencies {} Hz",
                convention_name(*c),
                freqs
                    .iter()
                    .map(|v| format!("{v:.4}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
            if *c == spec.string.bha {
                exact_of_study.push((top, name, freqs));
            }
        }
    }
    out.tables.push(
        Table::new("exact_frequencies")
            .with("bha_convention", ColumnData::Str(conv))
            .with("top_condition", ColumnData::Str(top_col))
            .with("mode", ColumnData::I64(mode_col))
            .with("frequency_hz", ColumnData::F64(hz))
            .with("period_s", ColumnData::F64(period))
            .with("count_evaluations", ColumnData::I64(counts)),
    );
    // FE-chain convergence against the exact frequencies of the study's convention
    let (mut el, mut top_c, mut mode_c, mut fr_c, mut err_c, mut order_c) =
        (vec![], vec![], vec![], vec![], vec![], vec![]);
    for (top, name, exact) in &exact_of_study {
        let mut previous: Option<Vec<f64>> = None;
        for &n in &f.chain_elements {
            let chain = StringChain::new(string, n)?;
            let eig = chain.eigen(*top)?;
            let skip = usize::from(*top == TopCondition::FreeWithTopDrive);
            let mut errors = Vec::new();
            for (j, e) in exact.iter().enumerate() {
                let w = eig.omegas_rad_s[j + skip] / (2.0 * std::f64::consts::PI);
                let rel = (w - e) / e;
                el.push(n as i64);
                top_c.push(name.to_string());
                mode_c.push(j as i64 + 1);
                fr_c.push(w);
                err_c.push(rel);
                order_c.push(previous.as_ref().map(|p| (p[j].abs() / rel.abs()).log2()));
                errors.push(rel);
            }
            previous = Some(errors);
        }
    }
    out.tables.push(
        Table::new("chain_convergence")
            .with("elements", ColumnData::I64(el))
            .with("top_condition", ColumnData::Str(top_c))
            .with("mode", ColumnData::I64(mode_c))
            .with("frequency_hz", ColumnData::F64(fr_c))
            .with("relative_error", ColumnData::F64(err_c))
            .with("observed_order", ColumnData::OptF64(order_c)),
    );
    // closed loop at the set point, with and without the friction slope
    let speed = string.top_drive.setpoint_rad_s;
    let (mut case, mut mode_l, mut fr_l, mut zeta_l) = (vec![], vec![], vec![], vec![]);
    for (with, name) in [(false, "without_friction"), (true, "with_friction")] {
        let modes = closed_loop_modes(string, f.closed_loop_elements, speed, with)?;
        for (j, (fr, z)) in modes.iter().take(f.modes).enumerate() {
            case.push(name.to_string());
            mode_l.push(j as i64 + 1);
            fr_l.push(*fr);
            zeta_l.push(*z);
        }
        let unstable = modes.iter().take(f.modes).filter(|m| m.1 < 0.0).count();
        out.notes.push(format!(
            "closed loop at {:.1} rpm {name}: {}{}",
            speed * 30.0 / std::f64::consts::PI,
            modes
                .iter()
                .take(f.modes)
                .map(|(fr, z)| format!("{fr:.4} Hz (zeta {z:.4})"))
                .collect::<Vec<_>>()
                .join(", "),
            if unstable > 0 {
                format!("; {unstable} mode(s) with negative damping: the falling friction law destabilizes the steady rotation")
            } else {
                String::new()
            }
        ));
    }
    out.tables.push(
        Table::new("closed_loop_modes")
            .with("case", ColumnData::Str(case))
            .with("mode", ColumnData::I64(mode_l))
            .with("frequency_hz", ColumnData::F64(fr_l))
            .with("damping_ratio", ColumnData::F64(zeta_l)),
    );
    // mode shapes along the depth
    let md = string.measured_depth_m();
    let depths: Vec<f64> = (0..=200).map(|k| md * k as f64 / 200.0).collect();
    for (top, name, exact) in &exact_of_study {
        let model = ExactString::new(string, *top)?;
        for (j, fr) in exact.iter().enumerate() {
            let mode = model.mode(2.0 * std::f64::consts::PI * fr);
            let values: Vec<f64> = depths
                .iter()
                .map(|&x| model.mode_value_at(&mode, x))
                .collect();
            let peak = values.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            out.record.push(RecordItem::Curve {
                entity: format!("mode_shapes/{name}/mode_{}", j + 1),
                label: format!("mode {} ({fr:.3} Hz), scaled to peak 1", j + 1),
                x_axis: XAxis::DEPTH_M,
                xs: depths.clone(),
                ys: values.iter().map(|v| v / peak).collect(),
            });
        }
    }
    out.record.push(string_schematic(string));
    out.counters
        .insert("conventions".into(), conventions.len() as u64);
    Ok(out)
}

/// `string_depth_sweep`: first frequencies against the measured depth (the drill pipe takes
/// the change), free top with the top drive, clamped top, and the closed loop.
pub fn string_depth_sweep(
    study: &Study,
    spec: &StringDepthSweepSpec,
) -> Result<StudyOutput, Error> {
    let base = study.drill_string()?;
    let d = &spec.depths;
    let mut out = StudyOutput::default();
    let (mut md_c, mut case_c, mut mode_c, mut fr_c, mut zeta_c) =
        (vec![], vec![], vec![], vec![], vec![]);
    let base_md = base.measured_depth_m();
    let mut first: std::collections::BTreeMap<&str, (Vec<f64>, Vec<f64>)> = Default::default();
    for md in d.depths_m() {
        let s = base.with_measured_depth(md)?;
        for (top, name) in TOPS {
            let (freqs, _) = exact_elastic_hz(&s, top, d.modes, 1e-12)?;
            for (j, fr) in freqs.iter().enumerate() {
                md_c.push(md);
                case_c.push(name.to_string());
                mode_c.push(j as i64 + 1);
                fr_c.push(*fr);
                zeta_c.push(None);
            }
            let e = first.entry(name).or_default();
            e.0.push(md);
            e.1.push(freqs[0]);
        }
        if d.closed_loop_elements > 0 {
            let n = ((d.closed_loop_elements as f64 * md / base_md).round() as usize).max(8);
            let modes = closed_loop_modes(&s, n, s.top_drive.setpoint_rad_s, false)?;
            for (j, (fr, z)) in modes.iter().take(d.modes).enumerate() {
                md_c.push(md);
                case_c.push("closed_loop".into());
                mode_c.push(j as i64 + 1);
                fr_c.push(*fr);
                zeta_c.push(Some(*z));
            }
            let e = first.entry("closed_loop").or_default();
            e.0.push(md);
            e.1.push(modes[0].0);
        }
    }
    for (name, (xs, ys)) in &first {
        out.record.push(RecordItem::Curve {
            entity: format!("first_frequency_hz/{name}"),
            label: format!("first frequency [Hz], {name}"),
            x_axis: XAxis::DEPTH_M,
            xs: xs.clone(),
            ys: ys.clone(),
        });
    }
    if let (Some(a), Some(b)) = (first.get("free_top_drive"), first.get("clamped")) {
        out.notes.push(format!(
            "first frequency from {:.0} m to {:.0} m: free top {:.4} -> {:.4} Hz, clamped {:.4} -> {:.4} Hz",
            a.0[0],
            a.0[a.0.len() - 1],
            a.1[0],
            a.1[a.1.len() - 1],
            b.1[0],
            b.1[b.1.len() - 1]
        ));
    }
    out.tables.push(
        Table::new("frequency_vs_depth")
            .with("measured_depth_m", ColumnData::F64(md_c))
            .with("case", ColumnData::Str(case_c))
            .with("mode", ColumnData::I64(mode_c))
            .with("frequency_hz", ColumnData::F64(fr_c))
            .with("damping_ratio", ColumnData::OptF64(zeta_c)),
    );
    out.record.push(string_schematic(base));
    Ok(out)
}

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
    method: OdeMethod,
    rtol: f64,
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
        atol: sim.atol,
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
    let (main, traj) = run_stick_slip(string, spec, sim.elements, sim.method, sim.rtol, "main")?;
    let mut runs = vec![main];
    if let Some(n) = sim.convergence_elements.filter(|&n| n > 0) {
        runs.push(run_stick_slip(string, spec, n, sim.method, sim.rtol, "convergence")?.0);
    }
    for (k, c) in sim.compare.iter().enumerate() {
        runs.push(
            run_stick_slip(
                string,
                spec,
                c.elements.unwrap_or(sim.elements),
                c.method,
                c.rtol,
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
    let m = |r: &StickSlipRun, f: fn(&StickSlipMetrics) -> f64| r.metrics.as_ref().map(f);
    let col = |f: fn(&StickSlipMetrics) -> f64| {
        ColumnData::OptF64(runs.iter().map(|r| m(r, f)).collect())
    };
    out.tables.push(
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
                ColumnData::Str(
                    runs.iter()
                        .map(|r| format!("{:?}", r.method).to_lowercase())
                        .collect(),
                ),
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
                ColumnData::F64(vec![1.0 / clamped[0]; runs.len()]),
            )
            .with(
                "first_period_free_s",
                ColumnData::F64(vec![1.0 / free[0]; runs.len()]),
            ),
    );
    if let Some(x) = runs[0].metrics {
        out.notes.push(format!(
            "{} elements, {:?} rtol {:e}: {:.3} s wall, {} steps; stick-slip {}: bit speed {:.2} .. {:.2} rad/s, surface torque mean {:.0} N m, peak-to-peak {:.0} N m, stick fraction {:.3}, period {:.2} s (first natural period {:.2} s clamped, {:.2} s free top)",
            runs[0].elements, runs[0].method, runs[0].rtol, runs[0].wall_s, runs[0].steps,
            if x.stick_slip { "develops" } else { "does not develop" },
            x.bit_speed_min_rad_s, x.bit_speed_max_rad_s, x.surface_torque_mean_n_m,
            x.surface_torque_peak_to_peak_n_m, x.stick_fraction, x.period_s,
            1.0 / clamped[0], 1.0 / free[0]
        ));
    }
    if let (Some(a), Some(b)) = (runs[0].metrics, runs.get(1).and_then(|r| r.metrics)) {
        let rel = |p: f64, q: f64| (q - p).abs() / p.abs().max(1e-12);
        out.notes.push(format!(
            "{} -> {} elements: bit speed max {:+.2} %, torque mean {:+.2} %, torque peak-to-peak {:+.2} %, stick fraction {:+.3} (absolute), period {:+.2} %",
            runs[0].elements, runs[1].elements,
            100.0 * rel(a.bit_speed_max_rad_s, b.bit_speed_max_rad_s),
            100.0 * rel(a.surface_torque_mean_n_m, b.surface_torque_mean_n_m),
            100.0 * rel(a.surface_torque_peak_to_peak_n_m, b.surface_torque_peak_to_peak_n_m),
            b.stick_fraction - a.stick_fraction,
            100.0 * rel(a.period_s, b.period_s),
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
    out.record.push(string_schematic(string));
    out.counters.insert("steps".into(), runs[0].steps as u64);
    out.counters
        .insert("rhs_evaluations".into(), runs[0].rhs as u64);
    Ok(out)
}
