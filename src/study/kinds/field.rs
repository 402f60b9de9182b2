//! The forward study kinds of field strings: `string_frequencies`, `string_depth_sweep`
//! (`stick_slip` is in [`super::stick_slip`]). Spec in, library calls, tables and recording
//! items out; no files here.

use crate::drillstring::chain::StringChain;
use crate::drillstring::dynamics::{frequency_and_damping, StringDynamics};
use crate::drillstring::exact::{ExactString, TopCondition};
use crate::drillstring::record::BhaConvention;
use crate::drillstring::setpoint::SetpointProgram;
use crate::drillstring::DrillString;
use crate::error::{Error, NumericalError};
use crate::record::{ColumnData, Table};
use crate::study::output::{RecordItem, StudyOutput, XAxis};
use crate::study::plant::string::string_schematic;
use crate::study::spec::{StringDepthSweepSpec, StringFrequenciesSpec};
use crate::study::{Study, Subject};

const TOPS: [(TopCondition, &str); 2] = [
    (TopCondition::FreeWithTopDrive, "free_top_drive"),
    (TopCondition::Clamped, "clamped"),
];

/// The first `modes` elastic frequencies [Hz] of a string.
pub(super) fn exact_elastic_hz(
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
    let exact_of_study = exact_frequencies(&conventions, spec, &mut out)?;
    chain_convergence(string, &exact_of_study, &f.chain_elements, &mut out)?;
    closed_loop_table(string, f.closed_loop_elements, f.modes, &mut out)?;
    mode_shapes(string, &exact_of_study, &mut out)?;
    out.record.push(string_schematic(string));
    out.counters
        .insert("conventions".into(), conventions.len() as u64);
    Ok(out)
}

/// The exact frequencies of the study's convention per top condition.
type ExactOfStudy = Vec<(TopCondition, &'static str, Vec<f64>)>;

/// The `exact_frequencies` table (every convention, both tops) and the study's convention's
/// frequencies.
fn exact_frequencies(
    conventions: &[(BhaConvention, DrillString)],
    spec: &StringFrequenciesSpec,
    out: &mut StudyOutput,
) -> Result<ExactOfStudy, Error> {
    let f = &spec.frequencies;
    let convention_name = |c: BhaConvention| match c {
        BhaConvention::Sections => "sections",
        BhaConvention::UniformCollar => "uniform_collar",
    };
    let (mut conv, mut top_col, mut mode_col, mut hz, mut period, mut counts) =
        (vec![], vec![], vec![], vec![], vec![], vec![]);
    let mut exact_of_study = Vec::new();
    for (c, s) in conventions {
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
    Ok(exact_of_study)
}

/// The `chain_convergence` table: the FE chain against the exact frequencies of the study's
/// convention, with the observed order.
fn chain_convergence(
    string: &DrillString,
    exact_of_study: &ExactOfStudy,
    chain_elements: &[usize],
    out: &mut StudyOutput,
) -> Result<(), Error> {
    // FE-chain convergence against the exact frequencies of the study's convention
    let (mut el, mut top_c, mut mode_c, mut fr_c, mut err_c, mut order_c) =
        (vec![], vec![], vec![], vec![], vec![], vec![]);
    for (top, name, exact) in exact_of_study {
        let mut previous: Option<Vec<f64>> = None;
        for &n in chain_elements {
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
    Ok(())
}

/// The `closed_loop_modes` table: the loop linearized at the set point, with and without the
/// friction slope.
fn closed_loop_table(
    string: &DrillString,
    elements: usize,
    modes_reported: usize,
    out: &mut StudyOutput,
) -> Result<(), Error> {
    // closed loop at the set point, with and without the friction slope
    let speed = string.top_drive.setpoint_rad_s;
    let (mut case, mut mode_l, mut fr_l, mut zeta_l) = (vec![], vec![], vec![], vec![]);
    for (with, name) in [(false, "without_friction"), (true, "with_friction")] {
        let modes = closed_loop_modes(string, elements, speed, with)?;
        for (j, (fr, z)) in modes.iter().take(modes_reported).enumerate() {
            case.push(name.to_string());
            mode_l.push(j as i64 + 1);
            fr_l.push(*fr);
            zeta_l.push(*z);
        }
        let unstable = modes
            .iter()
            .take(modes_reported)
            .filter(|m| m.1 < 0.0)
            .count();
        out.notes.push(format!(
            "closed loop at {:.1} rpm {name}: {}{}",
            speed * 30.0 / std::f64::consts::PI,
            modes
                .iter()
                .take(modes_reported)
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
    Ok(())
}

/// The exact mode shapes along the depth, each scaled to peak 1.
fn mode_shapes(
    string: &DrillString,
    exact_of_study: &ExactOfStudy,
    out: &mut StudyOutput,
) -> Result<(), Error> {
    // mode shapes along the depth
    let md = string.measured_depth_m();
    let depths: Vec<f64> = (0..=200).map(|k| md * k as f64 / 200.0).collect();
    for (top, name, exact) in exact_of_study {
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
    Ok(())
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
