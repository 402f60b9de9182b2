//! Study kinds `natural_frequencies` (Table 3) and `friction_law` (Fig. 2).

use crate::continuous::{ContinuousModel, RootStatus};
use crate::error::Error;
use crate::record::{ColumnData, Table};
use crate::study::output::{RecordItem, StudyOutput, XAxis};
use crate::study::spec::{FrictionLawSpec, NaturalFrequenciesSpec};
use crate::study::Study;

/// Table 3: every natural frequency and mode below λmax.
pub fn natural_frequencies(
    study: &Study,
    spec: &NaturalFrequenciesSpec,
) -> Result<StudyOutput, Error> {
    let model_section = spec.model.clone();
    let solver = spec.solver.clone();
    let outputs = spec.outputs.clone();
    let mut model = ContinuousModel::from_bench(study.bench()?)?;
    if model_section.left_end != model.left || model_section.right_end != model.right {
        model = ContinuousModel::new(
            model.shaft,
            model.inertias.clone(),
            model_section.left_end,
            model_section.right_end,
        )?;
    }
    let spectrum = model.natural_frequencies(solver.lambda_max, solver.relative_tolerance)?;
    let modes = model.modes(&spectrum.lambdas);
    let mut out = StudyOutput::default();
    if let RootStatus::Degraded(msg) = &spectrum.status {
        out.warnings.push(format!("root search degraded: {msg}"));
    }
    let gram = modes.inertia_gram();
    let mut orthonormality_error = 0.0f64;
    for i in 0..gram.nrows() {
        for j in 0..gram.ncols() {
            let target = if i == j { 1.0 } else { 0.0 };
            orthonormality_error = orthonormality_error.max((gram[(i, j)] - target).abs());
        }
    }
    if orthonormality_error > 1e-10 {
        out.warnings.push(format!(
            "modes M-orthonormal only to {orthonormality_error:.3e}"
        ));
    }
    out.counters
        .insert("modes_found".into(), spectrum.lambdas.len() as u64);
    out.counters.insert(
        "count_evaluations".into(),
        spectrum.counters.count_evaluations,
    );
    out.counters.insert(
        "residual_evaluations".into(),
        spectrum.counters.residual_evaluations,
    );
    out.counters
        .insert("brent_roots".into(), spectrum.counters.brent_roots);

    let reference = study.reference_tables()?;
    let n = spectrum.lambdas.len();
    let mode_numbers: Vec<i64> = (1..=n as i64).collect();
    let freq_hz: Vec<f64> = spectrum.lambdas.iter().map(|&l| model.freq_hz(l)).collect();
    let lookup = |mode: i64| {
        reference
            .as_ref()
            .and_then(|r| r.table3.rows.iter().find(|row| row.mode as i64 == mode))
    };
    let paper_lambda: Vec<Option<f64>> = mode_numbers
        .iter()
        .map(|&m| lookup(m).map(|r| r.lambda))
        .collect();
    let paper_freq: Vec<Option<f64>> = mode_numbers
        .iter()
        .map(|&m| lookup(m).map(|r| r.freq_hz))
        .collect();
    let rel_diff: Vec<Option<f64>> = paper_lambda
        .iter()
        .zip(&spectrum.lambdas)
        .map(|(p, l)| p.map(|p| (l - p) / p))
        .collect();
    out.tables.push(
        Table::new("natural_frequencies")
            .with("mode", ColumnData::I64(mode_numbers.clone()))
            .with("lambda", ColumnData::F64(spectrum.lambdas.clone()))
            .with("freq_hz", ColumnData::F64(freq_hz.clone()))
            .with(
                "omega_rad_s",
                ColumnData::F64(
                    spectrum
                        .lambdas
                        .iter()
                        .map(|&l| model.omega_rad_s(l))
                        .collect(),
                ),
            )
            .with("paper_lambda", ColumnData::OptF64(paper_lambda))
            .with("paper_freq_hz", ColumnData::OptF64(paper_freq))
            .with("rel_diff", ColumnData::OptF64(rel_diff))
            .with(
                "bracket_half_width",
                ColumnData::F64(spectrum.bracket_half_widths.clone()),
            ),
    );

    let points = outputs.mode_shape_points;
    let length = model.shaft.length_m;
    let xs: Vec<f64> = (0..points)
        .map(|i| length * i as f64 / (points - 1) as f64)
        .collect();
    let (mut col_mode, mut col_x, mut col_theta) = (Vec::new(), Vec::new(), Vec::new());
    for j in 0..n {
        let ys: Vec<f64> = xs.iter().map(|&x| modes.value(j, x / length)).collect();
        out.record.push(RecordItem::Curve {
            entity: format!("modes/mode_{:02}", j + 1),
            label: format!(
                "mode {} (lambda = {:.6}, {:.2} Hz)",
                j + 1,
                spectrum.lambdas[j],
                freq_hz[j]
            ),
            x_axis: XAxis::POSITION_MM,
            xs: xs.clone(),
            ys: ys.clone(),
        });
        col_mode.extend(std::iter::repeat_n(j as i64 + 1, points));
        col_x.extend_from_slice(&xs);
        col_theta.extend(ys);
    }
    out.tables.push(
        Table::new("mode_shapes")
            .with("mode", ColumnData::I64(col_mode))
            .with("x_m", ColumnData::F64(col_x))
            .with("theta", ColumnData::F64(col_theta)),
    );
    out.record.push(RecordItem::Bars {
        entity: "frequencies/freq_hz".into(),
        values: freq_hz.clone(),
    });
    out.record.push(RecordItem::SeriesByIndex {
        entity: "frequencies/lambda".into(),
        timeline: "mode".into(),
        index: mode_numbers,
        values: spectrum.lambdas.clone(),
    });
    out.record.push(RecordItem::Markdown {
        entity: "parameters".into(),
        text: parameters_markdown(study, study.bench()?, &model),
    });
    Ok(out)
}

/// Fig. 2: Ψ2 and its slope on a grid of η.
pub fn friction_law(study: &Study, spec: &FrictionLawSpec) -> Result<StudyOutput, Error> {
    let curve = spec.friction_curve.clone();
    let psi = study.bench()?.psi2();
    let etas: Vec<f64> = (0..curve.points)
        .map(|i| {
            curve.eta_min + (curve.eta_max - curve.eta_min) * i as f64 / (curve.points - 1) as f64
        })
        .collect();
    let values: Vec<f64> = etas.iter().map(|&e| psi.value(e)).collect();
    let slopes: Vec<f64> = etas.iter().map(|&e| psi.slope(e)).collect();
    let mut out = StudyOutput::default();
    out.counters.insert(
        "newton_iterations_eta1".into(),
        psi.newton_iterations as u64,
    );
    out.tables.push(
        Table::new("friction_law")
            .with("eta", ColumnData::F64(etas.clone()))
            .with("psi2", ColumnData::F64(values.clone()))
            .with("dpsi2_deta", ColumnData::F64(slopes.clone())),
    );
    out.tables.push(
        Table::new("friction_constants")
            .with(
                "name",
                ColumnData::Str(vec![
                    "alpha_s".into(),
                    "lambda_s".into(),
                    "eta1".into(),
                    "b".into(),
                ]),
            )
            .with(
                "value",
                ColumnData::F64(vec![psi.alpha_s, psi.lambda_s, psi.eta1, psi.b]),
            ),
    );
    out.record.push(RecordItem::Curve {
        entity: "friction/psi2".into(),
        label: "Psi2(eta)".into(),
        x_axis: XAxis::ETA_MILLI,
        xs: etas.clone(),
        ys: values,
    });
    out.record.push(RecordItem::Curve {
        entity: "friction/dpsi2_deta".into(),
        label: "dPsi2/deta".into(),
        x_axis: XAxis::ETA_MILLI,
        xs: etas,
        ys: slopes,
    });
    out.record.push(RecordItem::Markdown {
        entity: "parameters".into(),
        text: format!(
            "# Psi2 friction law (Eq. 4-7)\n\n| symbol | value |\n|---|---|\n| alpha_s | {} |\n| lambda_s | {} |\n| eta1 (Eq. 6, {} Newton steps) | {:.12} |\n| B (Eq. 7) | {:.12} |\n| omega0 [rad/s] | {:.6e} |\n",
            psi.alpha_s, psi.lambda_s, psi.newton_iterations, psi.eta1, psi.b, study.bench()?.friction_speed_scale_rad_s
        ),
    });
    Ok(out)
}

fn parameters_markdown(
    study: &Study,
    bench: &crate::bench::Bench,
    model: &ContinuousModel,
) -> String {
    let mut s = format!(
        "# {}\n\n{}\n\n| parameter | value | source |\n|---|---|---|\n",
        study.name,
        study.description()
    );
    for (path, q) in bench.record.quantities() {
        s.push_str(&format!("| `{path}` | {} | {} |\n", q.value, q.source));
    }
    s.push_str(&format!(
        "\nDerived: J = pi d^4/32 = {:.6e} m^4 (ERRATA 1), T = l/c = {:.6e} s, rho J l = {:.6e} kg m^2, node gammas = {:?}\n",
        model.shaft.polar_moment_m4,
        model.shaft.time_scale_s(),
        model.shaft.reference_inertia_kg_m2(),
        model.node_gammas()
    ));
    s
}
