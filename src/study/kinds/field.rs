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
use crate::study::spec::{StickSlipSpec, StringDepthSweepSpec, StringFrequenciesSpec};
use crate::study::{Study, Subject};

const TOPS: [(TopCondition, &str); 2] = [
    (TopCondition::FreeWithTopDrive, "free_top_drive"),
    (TopCondition::Clamped, "clamped"),
];

/// The field runs' integrator: Tsitouras 4(5) at (rtol, atol).
fn tsit45(rtol: f64, atol: f64) -> IntegratorSettings {
    IntegratorSettings {
        rtol,
        atol,
        method: OdeMethod::Tsit45,
        ..Default::default()
    }
}

/// The field estimators' integrator: `[estimator]` method at (rtol, atol).
fn estimator_settings(
    e: &crate::study::spec::field_kinds::FieldEstimatorSection,
) -> IntegratorSettings {
    IntegratorSettings {
        method: e.method,
        ..tsit45(e.rtol, e.atol)
    }
}

/// The string with a study's `[truth]` values (μ_s, ratio, tight spot) over the file's.
fn truth_string(
    base: &DrillString,
    t: &crate::study::spec::field_kinds::FieldTruthSection,
) -> Result<DrillString, Error> {
    let mut s = base.clone();
    if let Some(mu) = t.wall_friction_coefficient {
        s.wall_friction.static_coefficient = mu;
    }
    if let Some(r) = t.dynamic_ratio {
        s.wall_friction.dynamic_ratio = r;
    }
    if let Some(spot) = t.tight_spot {
        s.tight_spots = vec![crate::drillstring::TightSpot {
            measured_depth_m: spot.depth_m,
            level_n_m: spot.level_n_m,
        }];
    }
    s.validate()?;
    Ok(s)
}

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

/// The string's sections as a 2-D schematic: depth along x [m], one strip per section at a
/// height proportional to its OD, the survey's inclination as a polyline above.
fn string_schematic(string: &DrillString) -> RecordItem {
    let b = string.section_boundaries_m();
    let palette = [
        [90, 90, 200],
        [200, 120, 40],
        [60, 160, 60],
        [180, 60, 60],
        [120, 60, 160],
    ];
    let scale = 0.05 * string.measured_depth_m()
        / string
            .sections
            .iter()
            .map(|s| s.outer_diameter_m)
            .fold(0.0, f64::max);
    let md = string.measured_depth_m();
    let mut strips = Vec::new();
    // a section shorter than a tenth of the string (the BHA's) is labelled by a point in a row
    // of its own below the string (rerun's y points down; the strips reach 0.025 MD), so that
    // the labels of neighbouring sections do not overlap
    let mut short_labels = Vec::new();
    for (k, s) in string.sections.iter().enumerate() {
        let h = 0.5 * s.outer_diameter_m * scale;
        let label = format!(
            "{}: {:.1} m, OD {:.1} mm, ID {:.1} mm",
            s.label,
            s.length_m,
            1e3 * s.outer_diameter_m,
            1e3 * s.inner_diameter_m
        );
        let colour = palette[k % palette.len()];
        let long = s.length_m >= 0.1 * md;
        if !long {
            let row = short_labels.len() as f64 + 1.0;
            short_labels.push((
                [0.5 * (b[k] + b[k + 1]), 0.025 * md + 0.03 * md * row],
                label.clone(),
                colour,
                3.0,
            ));
        }
        strips.push((
            vec![
                [b[k], -h],
                [b[k + 1], -h],
                [b[k + 1], h],
                [b[k], h],
                [b[k], -h],
            ],
            if long { label } else { String::new() },
            colour,
        ));
    }
    let survey: Vec<[f64; 2]> = (0..=50)
        .map(|k| {
            let x = md * k as f64 / 50.0;
            [
                x,
                -0.2 * md - 0.1 * md * string.survey.inclination_at(x).to_degrees() / 90.0,
            ]
        })
        .collect();
    strips.push((
        survey,
        "inclination (down = more inclined; 90 deg = 0.1 MD)".into(),
        [120, 120, 120],
    ));
    let points = vec![
        (
            [0.0, 0.0],
            "surface (top drive)".to_string(),
            [0, 0, 0],
            6.0,
        ),
        ([md, 0.0], format!("bit, MD {md:.0} m"), [0, 0, 0], 6.0),
    ];
    let points: Vec<_> = points.into_iter().chain(short_labels).collect();
    RecordItem::Shapes2D {
        entity: "string/schematic".into(),
        strips,
        points,
    }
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

/// `field_estimate`: synthetic surface torque and speed from a finer truth chain plus noise,
/// then [`crate::inverse::estimate`] on the [`StringOperator`] (the same estimator as the
/// bench's: LM on the output error, intervals with their parts).
pub fn field_estimate(
    study: &Study,
    spec: &crate::study::spec::FieldEstimateSpec,
) -> Result<StudyOutput, Error> {
    use crate::drillstring::parameters::StringParameter;
    use crate::drillstring::TightSpot;
    use crate::forward::string::StringOperator;
    use crate::forward::{Channel, ForwardOperator, ModelParameter, Unknown};
    use crate::measurement::{FieldMeasurement, MeasuredChannel, MeasuredData};
    let base = study.drill_string()?;
    let mut out = StudyOutput::default();
    let mut truth = std::collections::BTreeMap::new();
    let mut clean: Option<Vec<Vec<f64>>> = None;
    let mut schematic = base.clone();
    // the data: synthetic from a finer truth chain plus noise, or a measurement file
    let (data, program, times, start) = match (&spec.truth, &spec.measurement) {
        (Some(t), _) => {
            let protocol = spec.protocol.as_ref().expect("validated");
            let truth_string = truth_string(base, t)?;
            let times = protocol.times_s();
            let program = protocol.program();
            let mut truth_op = StringOperator::new(
                truth_string.clone(),
                t.elements,
                program.clone(),
                tsit45(t.rtol, 1e-9),
                times.clone(),
            );
            truth_op.start = protocol.start;
            let started = Instant::now();
            let (data, mean, signals) =
                synthetic_surface_data(&truth_op, &spec.noise, spec.noise.seed, "field estimate")?;
            out.notes.push(format!(
                "data: {}-element truth ({:.2} s), noise sigma {:.1} N m (torque, {:.1} % of its mean {:.0} N m) and {} rad/s (speed), seed {}; estimator {} elements, discrepancy reference {} elements",
                t.elements,
                started.elapsed().as_secs_f64(),
                spec.noise.torque_sigma_fraction * mean,
                100.0 * spec.noise.torque_sigma_fraction,
                mean,
                spec.noise.speed_sigma_rad_s,
                spec.noise.seed,
                spec.estimator.elements,
                2 * spec.estimator.elements
            ));
            for p in [
                StringParameter::WallFrictionCoefficient,
                StringParameter::DynamicRatio,
                StringParameter::TightSpotDepth,
                StringParameter::TightSpotLevel,
            ] {
                let v = truth_op.value(p);
                if v.is_finite()
                    && !(matches!(
                        p,
                        StringParameter::TightSpotDepth | StringParameter::TightSpotLevel
                    ) && truth_string.tight_spots.is_empty())
                {
                    truth.insert(p.name().to_string(), v);
                }
            }
            clean = Some(signals);
            schematic = truth_string;
            (data, program, times, protocol.start)
        }
        (None, Some(m)) => {
            let fm = FieldMeasurement::read(&m.file).map_err(|e| {
                Error::Input(crate::error::InputError {
                    file: e.file.clone(),
                    key: e.column.clone(),
                    line: e.row.map(|r| r + 1),
                    reason: e.reason.clone(),
                })
            })?;
            let mut channels = Vec::new();
            if let Some(tq) = &fm.surface_torque_n_m {
                let mean = tq.iter().map(|v| v.abs()).sum::<f64>() / tq.len() as f64;
                channels.push(MeasuredChannel {
                    channel: Channel::SurfaceTorque,
                    values: tq.clone(),
                    sigma: spec.noise.torque_sigma_fraction * mean,
                });
            }
            if let Some(w) = &fm.surface_speed_rad_s {
                channels.push(MeasuredChannel {
                    channel: Channel::SurfaceSpeed,
                    values: w.clone(),
                    sigma: spec.noise.speed_sigma_rad_s,
                });
            }
            let program = fm.setpoint_program();
            out.notes.push(format!(
                "data: {} ({} samples, set point as {} program points); misfit weights from [noise]",
                fm.file.display(),
                fm.time_s.len(),
                program.points.len()
            ));
            let start = if program.at(0.0).abs() > 1e-9 {
                crate::forward::string::StartState::SteadyRotation
            } else {
                crate::forward::string::StartState::Rest
            };
            (
                MeasuredData {
                    file: fm.file.clone(),
                    time_s: fm.time_s.clone(),
                    voltage_v: fm.setpoint_rad_s.clone(),
                    channels,
                },
                program,
                fm.time_s.clone(),
                start,
            )
        }
        (None, None) => return Err(Error::Run("no data (validated)".into())),
    };
    // the estimator: the string file's values except the unknowns' starts
    let mut estimator_string = base.clone();
    let tight_unknown = spec.unknowns.iter().any(|u| {
        matches!(
            u.parameter,
            StringParameter::TightSpotDepth | StringParameter::TightSpotLevel
        )
    });
    if tight_unknown {
        estimator_string.tight_spots = vec![TightSpot {
            measured_depth_m: 0.5 * base.measured_depth_m(),
            level_n_m: 0.0,
        }];
    }
    let mut op = StringOperator::new(
        estimator_string,
        spec.estimator.elements,
        program.clone(),
        estimator_settings(&spec.estimator),
        times.clone(),
    );
    op.start = start;
    for u in &spec.unknowns {
        op.set_value(u.parameter, u.initial);
    }
    let reference = estimator_basis(&mut op, &spec.estimator);
    let unknowns: Vec<Unknown<StringParameter>> =
        spec.unknowns.iter().map(|u| u.unknown()).collect();
    let spinner = crate::progress::spinner(&format!("{}: field estimation", study.name));
    let report = crate::inverse::estimation::estimate(
        &op,
        Some(&reference),
        data.clone(),
        unknowns,
        &spec.estimation,
    );
    spinner.finish_and_clear();
    super::estimate::write_report(&report, &data, Some(&truth), &mut out);
    for e in &report.estimates {
        if let Some(t) = truth.get(e.parameter.name()) {
            out.notes.push(format!(
                "{} = {:.5} (95 % [{:.5}, {:.5}]), truth {t:.5}: error {:+.3} %, {}",
                e.parameter.name(),
                e.estimate,
                e.interval.low,
                e.interval.high,
                100.0 * (e.estimate - t) / t,
                if e.interval.low <= *t && *t <= e.interval.high {
                    "covered"
                } else {
                    "NOT covered"
                }
            ));
        }
    }
    if let Some(clean) = &clean {
        for (c, sig) in Channel::FIELD.iter().zip(clean) {
            out.record.push(RecordItem::SeriesByTime {
                entity: format!("signals/{}/truth_noise_free", c.name()),
                timeline: "time".into(),
                times_s: times.clone(),
                values: sig.clone(),
            });
        }
    }
    out.record.push(string_schematic(&schematic));
    Ok(out)
}

/// `field_information`: σ_CRB of a tight spot's depth (and level) along the string, per
/// protocol, from the Fisher information of the truth chain's surface torque and speed
/// ([`crate::inverse::information::cramer_rao`]); the wall-friction coefficient held, and free.
pub fn field_information(
    study: &Study,
    spec: &crate::study::spec::FieldInformationSpec,
) -> Result<StudyOutput, Error> {
    use crate::drillstring::parameters::StringParameter as P;
    use crate::drillstring::TightSpot;
    use crate::forward::string::StringOperator;
    use crate::forward::{Channel, ForwardOperator};
    let base = study.drill_string()?;
    let info = &spec.information;
    let mut out = StudyOutput::default();
    let (mut proto_c, mut depth_c, mut nuis_c, mut sd_c, mut sl_c, mut corr_c, mut cond_c) =
        (vec![], vec![], vec![], vec![], vec![], vec![], vec![]);
    // a depth whose σ_CRB exceeds the string's length is not identifiable: the number is the
    // pseudo-inverse of a near-singular Fisher matrix and changes from run to run
    let mut identifiable_c = vec![];
    let measured_depth_m = base.measured_depth_m();
    let mut worst: Vec<String> = Vec::new();
    for named in &spec.protocols {
        let p = &named.protocol;
        let settings = tsit45(spec.truth.rtol, 1e-9);
        let mut curve = (Vec::new(), Vec::new());
        for &d in &info.depths_m {
            let mut s = base.clone();
            s.tight_spots = vec![TightSpot {
                measured_depth_m: d,
                level_n_m: info.level_n_m,
            }];
            let mut op =
                StringOperator::new(s, spec.truth.elements, p.program(), settings, p.times_s());
            op.start = p.start;
            let torque = op
                .predict(&[Channel::SurfaceTorque])
                .map_err(|e| Error::Run(format!("{} at {d} m: {e}", named.name)))?
                .signals
                .remove(0);
            let mean = torque.iter().map(|v| v.abs()).sum::<f64>() / torque.len() as f64;
            let channels = [
                (
                    Channel::SurfaceTorque,
                    spec.noise.torque_sigma_fraction * mean,
                ),
                (Channel::SurfaceSpeed, spec.noise.speed_sigma_rad_s),
            ];
            let mut sets = vec![("friction_held", vec![P::TightSpotDepth, P::TightSpotLevel])];
            if info.with_friction_free {
                sets.push((
                    "friction_free",
                    vec![
                        P::TightSpotDepth,
                        P::TightSpotLevel,
                        P::WallFrictionCoefficient,
                    ],
                ));
            }
            for (name, wrt) in sets {
                let crb = crate::inverse::information::cramer_rao(&op, &channels, &wrt)?;
                proto_c.push(named.name.clone());
                depth_c.push(d);
                nuis_c.push(name.to_string());
                sd_c.push(crb.std[0]);
                identifiable_c.push(crb.std[0] < measured_depth_m);
                sl_c.push(crb.std[1]);
                corr_c.push(crb.correlation[0][1]);
                cond_c.push(crb.condition_number);
                if name == "friction_held" {
                    curve.0.push(d);
                    curve.1.push(crb.std[0]);
                }
            }
        }
        let finite: Vec<f64> = curve.1.iter().copied().filter(|v| v.is_finite()).collect();
        worst.push(format!(
            "{}: sigma_CRB(depth) {} m over {:.0}-{:.0} m (level {} N m, friction held)",
            named.name,
            if finite.is_empty() {
                "infinite".to_string()
            } else {
                format!(
                    "{:.3e} .. {:.3e}",
                    finite.iter().copied().fold(f64::INFINITY, f64::min),
                    finite.iter().copied().fold(0.0, f64::max)
                )
            },
            info.depths_m[0],
            info.depths_m[info.depths_m.len() - 1],
            info.level_n_m
        ));
        out.record.push(RecordItem::Curve {
            entity: format!("sigma_crb_depth_m/{}", named.name),
            label: format!("sigma_CRB(depth) [m], {}", named.name),
            x_axis: XAxis::DEPTH_M,
            xs: curve.0,
            ys: curve.1,
        });
    }
    out.notes.extend(worst);
    out.tables.push(
        Table::new("depth_information")
            .with("protocol", ColumnData::Str(proto_c))
            .with("tight_spot_depth_m", ColumnData::F64(depth_c))
            .with("nuisance", ColumnData::Str(nuis_c))
            .with("sigma_crb_depth_m", ColumnData::F64(sd_c))
            .with(
                "measured_depth_m",
                ColumnData::F64(vec![measured_depth_m; identifiable_c.len()]),
            )
            .with("depth_identifiable", ColumnData::Bool(identifiable_c))
            .with("sigma_crb_level_n_m", ColumnData::F64(sl_c))
            .with("correlation_depth_level", ColumnData::F64(corr_c))
            .with("condition_number", ColumnData::F64(cond_c)),
    );
    out.record.push(string_schematic(base));
    Ok(out)
}

/// Synthetic surface data of a string: the truth operator's torque and speed plus noise
/// (σ_τ = fraction × mean |τ|, σ_ω), as the estimators' weighted data; with the mean torque
/// and the noise-free signals (`Channel::FIELD` order).
fn synthetic_surface_data(
    truth: &crate::forward::string::StringOperator,
    noise: &crate::study::spec::field_kinds::FieldNoiseSection,
    seed: u64,
    label: &str,
) -> Result<(crate::measurement::MeasuredData, f64, Vec<Vec<f64>>), Error> {
    use crate::forward::{Channel, ForwardOperator};
    use crate::measurement::{MeasuredChannel, MeasuredData};
    let channels = Channel::FIELD.to_vec();
    let clean = truth
        .predict(&channels)
        .map_err(|e| Error::Run(format!("truth model ({label}): {e}")))?
        .signals;
    let mean = clean[0].iter().map(|v| v.abs()).sum::<f64>() / clean[0].len() as f64;
    let sigmas = [noise.torque_sigma_fraction * mean, noise.speed_sigma_rad_s];
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let mut measured = Vec::new();
    for (c, (sig, sigma)) in channels.iter().zip(clean.iter().zip(sigmas)) {
        let normal = Normal::new(0.0, sigma)
            .map_err(|e| NumericalError::new("surface noise", e.to_string()))?;
        measured.push(MeasuredChannel {
            channel: *c,
            values: sig.iter().map(|v| v + normal.sample(&mut rng)).collect(),
            sigma,
        });
    }
    let times = truth.sample_times_s().to_vec();
    Ok((
        MeasuredData {
            file: std::path::PathBuf::from(format!("synthetic ({label}), seed {seed}")),
            voltage_v: times.iter().map(|&t| truth.setpoint.at(t)).collect(),
            time_s: times,
            channels: measured,
        },
        mean,
        clean,
    ))
}

/// Sets the estimator's basis (chain, or the modal operator with `modes`) and returns its finer
/// reference: the chain with twice the elements, or the modal operator with twice the modes on
/// the same quadrature (at 24 modes, 120 and 240 quadrature elements gave the same ½χ² to 0.1:
/// the truncation, not the quadrature, limits it).
fn estimator_basis(
    op: &mut crate::forward::string::StringOperator,
    estimator: &crate::study::spec::field_kinds::FieldEstimatorSection,
) -> crate::forward::string::StringOperator {
    use crate::forward::string::StringBasis;
    let mut reference = op.clone();
    match estimator.modes {
        Some(modes) => {
            op.basis = StringBasis::Modal { modes };
            reference.basis = StringBasis::Modal { modes: 2 * modes };
        }
        None => reference.elements = 2 * estimator.elements,
    }
    reference
}

/// `field_localize`: the tight spot's depth and level through [`crate::inverse::localize`] on
/// the [`StringOperator`], data from a finer truth chain with noise; the nuisance optionally
/// calibrated on a tight-spot-free run.
pub fn field_localize(
    study: &Study,
    spec: &crate::study::spec::FieldLocalizeSpec,
) -> Result<StudyOutput, Error> {
    use crate::forward::string::StringOperator;
    use crate::forward::{Channel, ContactOperator, ForwardOperator, Unknown};
    use crate::inverse::localization::{localize, Calibration};
    let base = study.drill_string()?;
    let spot = spec.truth.tight_spot.expect("validated");
    let (depth, level) = (spot.depth_m, spot.level_n_m);
    // the truth without its tight spot (the calibration run) and with it (a level of 0: none)
    let mut truth_free_string = truth_string(base, &spec.truth)?;
    let spot_of_truth = std::mem::take(&mut truth_free_string.tight_spots);
    let times = spec.protocol.times_s();
    let program = spec.protocol.program();
    let mut truth_free = StringOperator::new(
        truth_free_string,
        spec.truth.elements,
        program.clone(),
        tsit45(spec.truth.rtol, 1e-9),
        times.clone(),
    );
    truth_free.start = spec.protocol.start;
    let mut truth_op = truth_free.clone();
    if level > 0.0 {
        truth_op.string.tight_spots = spot_of_truth;
    }
    let started = Instant::now();
    let (data, mean, _) = synthetic_surface_data(
        &truth_op,
        &spec.noise,
        spec.noise.seed,
        "with the tight spot",
    )?;
    let mut out = StudyOutput::default();
    out.notes.push(format!(
        "data: {}-element truth with a tight spot at {depth} m, {level} N m ({:.2} s); torque noise {:.1} N m (1 % of {:.0} N m), speed noise {} rad/s",
        spec.truth.elements,
        started.elapsed().as_secs_f64(),
        spec.noise.torque_sigma_fraction * mean,
        mean,
        spec.noise.speed_sigma_rad_s
    ));
    let mut op = StringOperator::new(
        base.clone(),
        spec.estimator.elements,
        program.clone(),
        estimator_settings(&spec.estimator),
        times.clone(),
    );
    op.start = spec.protocol.start;
    op.string.tight_spots.clear();
    for u in &spec.unknowns {
        op.set_value(u.parameter, u.initial);
    }
    let reference = estimator_basis(&mut op, &spec.estimator);
    let nuisance: Vec<Unknown<_>> = spec.unknowns.iter().map(|u| u.unknown()).collect();
    let calibration = if spec.calibrate {
        let (cal, _, _) = synthetic_surface_data(
            &truth_free,
            &spec.noise,
            spec.noise.seed + 1,
            "without the tight spot",
        )?;
        Some(Calibration {
            data: cal,
            held: nuisance.iter().map(|u| u.parameter).collect(),
        })
    } else {
        None
    };
    let spinner = crate::progress::spinner(&format!("{}: tight-spot localization", study.name));
    let stage = |s: &str| crate::progress::stage(&spinner, &format!("{}: {s}", study.name));
    let report = localize(
        &op,
        Some(&reference),
        data.clone(),
        nuisance,
        calibration,
        &spec.localization,
        &stage,
    );
    spinner.finish_and_clear();
    let mut truth = std::collections::BTreeMap::new();
    truth.insert("contact1_position_m".to_string(), depth);
    truth.insert("contact1_level_n_m".to_string(), level);
    if let Some(mu) = spec.truth.wall_friction_coefficient {
        truth.insert("wall_friction_coefficient".to_string(), mu);
    }
    super::localization::write_report(&report, &data, Some(&truth), &mut out);
    // the information limit at the true tight spot (truth model), nuisance paid for
    let crb = if level > 0.0 {
        let mut wrt = vec![truth_op.contact_position(0), truth_op.contact_level(0)];
        wrt.extend(report.nuisance.iter().map(|u| u.parameter));
        let channels: Vec<(Channel, f64)> =
            data.channels.iter().map(|c| (c.channel, c.sigma)).collect();
        match crate::inverse::information::cramer_rao(&truth_op, &channels, &wrt) {
            Ok(c) => Some((c.std[0], c.std[1] / level)),
            Err(e) => {
                out.warnings
                    .push(format!("the Cramér–Rao bound of the truth failed: {e}"));
                None
            }
        }
    } else {
        None
    };
    if let Some((sx, st)) = crb {
        out.notes.push(format!(
            "information limit at the true tight spot (truth model): sigma_CRB(depth) = {sx:.3} m, sigma_CRB(level) = {:.2} %",
            100.0 * st
        ));
    }
    out.tables.push(super::localization::result_table(
        &report,
        Some(&truth),
        crb,
        0.01,
    ));
    out.record.push(string_schematic(&truth_op.string));
    Ok(out)
}
