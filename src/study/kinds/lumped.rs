//! Study kinds of the lumped model: the frequency fit of Table 4 and the damping fit of Table 5.

use crate::continuous::ContinuousModel;
use crate::error::Error;
use crate::forward::build::fitted_chain;
use crate::lumped::fit::FrequencyFit;
use crate::record::{ColumnData, Table};
use crate::study::output::{RecordItem, StudyOutput, XAxis};
use crate::study::spec::{DampingFitSpec, LumpedFrequencyFitSpec};
use crate::study::Study;

/// Table 4: fit an N-node chain to the continuous frequencies for every requested N.
pub fn lumped_frequency_fit(
    study: &Study,
    spec: &LumpedFrequencyFitSpec,
) -> Result<StudyOutput, Error> {
    let section = spec.fit.clone();
    let bench = study.bench()?;
    let reference = study.reference_tables()?;
    let n_max = section.n_dof.iter().copied().max().unwrap_or(3);
    let continuous = ContinuousModel::from_bench(bench)?;
    let spectrum = continuous.first_frequencies(n_max, 1e-15)?;
    let targets = spectrum.lambdas.clone();
    let modes = continuous.modes(&targets);

    let mut out = StudyOutput::default();
    let mut fit_rows = FitRows::default();
    let (mut lay_n, mut lay_node, mut lay_x, mut lay_g, mut lay_fixed) =
        (vec![], vec![], vec![], vec![], vec![]);
    let (mut fr_n, mut fr_mode, mut fr_l, mut fr_c, mut fr_err) =
        (vec![], vec![], vec![], vec![], vec![]);
    let (mut st_n, mut st_k, mut st_psi, mut st_err, mut st_dist) =
        (vec![], vec![], vec![], vec![], vec![]);
    let (mut total_iters, mut total_evals) = (0u64, 0u64);
    for &n in &section.n_dof {
        let fit = FrequencyFit::paper(bench, n, &targets, section.objective)?;
        let runs = fit.solve_multistart(section.max_iterations, section.extra_starts, section.seed);
        let best = &runs[0];
        // different starts, same frequencies, different layouts: the fit is not unique
        let mut distinct = 0u64;
        for (k, run) in runs.iter().enumerate() {
            let dist = run
                .chain
                .x_star
                .iter()
                .zip(&best.chain.x_star)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            if k > 0 && run.max_rel_freq_err < 1e-4 && dist > 1e-3 {
                distinct += 1;
            }
            st_n.push(n as i64);
            st_k.push(k as i64);
            st_psi.push(run.psi_obj);
            st_err.push(run.max_rel_freq_err);
            st_dist.push(dist);
            total_iters += run.iterations;
            total_evals += run.residual_evaluations;
        }
        if distinct > 0 {
            out.notes.push(format!(
                "N = {n}: {distinct} start(s) reach the frequencies within 1e-4 with a layout more than 1e-3 away from the best: the fit is not unique"
            ));
        }
        let paper_row = reference
            .as_ref()
            .and_then(|r| r.table4.rows.iter().find(|row| row.n_dof == n));
        fit_rows.push(
            n,
            fit.n1,
            best,
            paper_row.map(|r| (r.psi_obj, r.n_conv)),
            distinct,
        );
        let free = fit.free_nodes();
        for i in 0..n {
            lay_n.push(n as i64);
            lay_node.push(i as i64 + 1);
            lay_x.push(best.chain.x_star[i]);
            lay_g.push(best.chain.gamma[i]);
            lay_fixed.push(!free.contains(&i));
        }
        for j in 0..n {
            fr_n.push(n as i64);
            fr_mode.push(j as i64 + 1);
            fr_l.push(best.lambdas[j]);
            fr_c.push(targets[j]);
            fr_err.push(if targets[j] == 0.0 {
                None
            } else {
                Some((best.lambdas[j] - targets[j]) / targets[j])
            });
        }
        fit_recording(n, best, &modes, &mut out);
    }
    out.counters.insert("fit_iterations".into(), total_iters);
    out.counters
        .insert("fit_residual_evaluations".into(), total_evals);
    out.tables.push(fit_rows.table());
    out.tables.push(
        Table::new("lumped_layout")
            .with("n_dof", ColumnData::I64(lay_n))
            .with("node", ColumnData::I64(lay_node))
            .with("x_star", ColumnData::F64(lay_x))
            .with("gamma", ColumnData::F64(lay_g))
            .with("fixed", ColumnData::Bool(lay_fixed)),
    );
    out.tables.push(
        Table::new("lumped_frequencies")
            .with("n_dof", ColumnData::I64(fr_n))
            .with("mode", ColumnData::I64(fr_mode))
            .with("lambda_lumped", ColumnData::F64(fr_l))
            .with("lambda_continuous", ColumnData::F64(fr_c))
            .with("rel_err", ColumnData::OptF64(fr_err)),
    );
    out.tables.push(
        Table::new("lumped_starts")
            .with("n_dof", ColumnData::I64(st_n))
            .with("start", ColumnData::I64(st_k))
            .with("psi_obj", ColumnData::F64(st_psi))
            .with("max_rel_freq_err", ColumnData::F64(st_err))
            .with("max_position_distance_to_best", ColumnData::F64(st_dist)),
    );
    Ok(out)
}

/// The fit in the recording: the objective per iteration, the layout, and per mode the lumped
/// and the continuous shape overlaid.
fn fit_recording(
    n: usize,
    best: &crate::lumped::fit::FrequencyFitResult,
    modes: &crate::continuous::modes::ModeSet,
    out: &mut StudyOutput,
) {
    // rerun: objective per iteration, layout, lumped vs continuous modes
    out.record.push(RecordItem::SeriesByIndex {
        entity: format!("fit/n{n:02}/log10_cost"),
        timeline: "iteration".into(),
        index: (0..best.history.len() as i64).collect(),
        values: best.history.iter().map(|c| c.max(1e-300).log10()).collect(),
    });
    out.record.push(RecordItem::Curve {
        entity: format!("fit/n{n:02}/layout_log10_gamma"),
        label: format!("N = {n}: log10 gamma at x*"),
        x_axis: XAxis::RELATIVE_POSITION_MILLI,
        xs: best.chain.x_star.clone(),
        ys: best.chain.gamma.iter().map(|g| g.log10()).collect(),
    });
    if let Ok(eig) = best.chain.eigen() {
        for j in 1..n {
            let sign = if (0..n)
                .map(|i| eig.modes[(i, j)] * modes.value(j, best.chain.x_star[i]))
                .sum::<f64>()
                < 0.0
            {
                -1.0
            } else {
                1.0
            };
            out.record.push(RecordItem::Curve {
                entity: format!("fit/n{n:02}/mode_{:02}/lumped", j + 1),
                label: format!("lumped mode {} (N = {n})", j + 1),
                x_axis: XAxis::RELATIVE_POSITION_MILLI,
                xs: best.chain.x_star.clone(),
                ys: (0..n).map(|i| sign * eig.modes[(i, j)]).collect(),
            });
            let xs: Vec<f64> = (0..=200).map(|k| k as f64 / 200.0).collect();
            out.record.push(RecordItem::Curve {
                entity: format!("fit/n{n:02}/mode_{:02}/continuous", j + 1),
                label: format!("continuous mode {}", j + 1),
                x_axis: XAxis::RELATIVE_POSITION_MILLI,
                ys: xs.iter().map(|&x| modes.value(j, x)).collect(),
                xs,
            });
        }
    }
}

#[derive(Default)]
struct FitRows {
    n: Vec<i64>,
    n1: Vec<i64>,
    iterations: Vec<i64>,
    evaluations: Vec<i64>,
    jacobians: Vec<i64>,
    psi: Vec<f64>,
    paper_psi: Vec<Option<f64>>,
    paper_nconv: Vec<Option<i64>>,
    err: Vec<f64>,
    termination: Vec<String>,
    distinct: Vec<i64>,
}

impl FitRows {
    fn push(
        &mut self,
        n: usize,
        n1: usize,
        r: &crate::lumped::fit::FrequencyFitResult,
        paper: Option<(f64, u64)>,
        distinct: u64,
    ) {
        self.n.push(n as i64);
        self.n1.push(n1 as i64);
        self.iterations.push(r.iterations as i64);
        self.evaluations.push(r.residual_evaluations as i64);
        self.jacobians.push(r.jacobian_evaluations as i64);
        self.psi.push(r.psi_obj);
        self.paper_psi.push(paper.map(|p| p.0));
        self.paper_nconv.push(paper.map(|p| p.1 as i64));
        self.err.push(r.max_rel_freq_err);
        self.termination.push(r.termination.clone());
        self.distinct.push(distinct as i64);
    }

    fn table(self) -> Table {
        Table::new("lumped_fit")
            .with("n_dof", ColumnData::I64(self.n))
            .with("n1", ColumnData::I64(self.n1))
            .with("iterations", ColumnData::I64(self.iterations))
            .with("evaluations", ColumnData::I64(self.evaluations))
            .with("jacobian_evaluations", ColumnData::I64(self.jacobians))
            .with("psi_obj", ColumnData::F64(self.psi))
            .with("paper_psi_obj", ColumnData::OptF64(self.paper_psi))
            .with(
                "paper_n_conv",
                ColumnData::OptF64(
                    self.paper_nconv
                        .iter()
                        .map(|v| v.map(|x| x as f64))
                        .collect(),
                ),
            )
            .with("max_rel_freq_err", ColumnData::F64(self.err))
            .with("distinct_layouts", ColumnData::I64(self.distinct))
            .with("termination", ColumnData::Str(self.termination))
    }
}

/// Table 5: fit the dampers of frequency-fitted chains to the continuous impulse response.
pub fn damping_fit(study: &Study, spec: &DampingFitSpec) -> Result<StudyOutput, Error> {
    use crate::lumped::damping::{continuous_system, ImpulseExperiment};
    let fit_section = spec.fit.clone();
    let section = spec.damping.clone();
    let bench = study.bench()?;
    let reference = study.reference_tables()?;
    let continuous = ContinuousModel::from_bench(bench)?;
    let n_max = section.n_dof.iter().copied().max().unwrap_or(3);
    let targets = continuous.first_frequencies(n_max, 1e-15)?.lambdas;
    let target_modes = continuous.modes(
        &continuous
            .natural_frequencies(section.target_lambda_max, 1e-15)?
            .lambdas,
    );
    let exp = ImpulseExperiment::paper(
        bench.time_scale_s(),
        bench.rotor2_position_m,
        section.epsilon_star,
        section.record_s,
        section.sample_step_s,
    );
    let motor = bench.reflected_motor_damping_n_m_s_per_rad();
    let outputs_m = [0.0, bench.rotor2_position_m, bench.shaft_length_m];
    let target = continuous_system(
        &target_modes,
        bench.distributed_damping_n_s,
        motor,
        &exp,
        &outputs_m,
    )
    .impulse_response(&exp);
    let times = exp.times_s();

    let mut out = StudyOutput::default();
    out.notes.push(format!(
        "impulse of Eq. 29 on J2: {} N m for {:.6e} s (eps* = {}), angular impulse {:.6e} N m s; Phi_obj in rad; target: {} continuous modes with D = {} N s and the motor damper {} N m s/rad at x = 0",
        exp.torque_n_m,
        exp.duration_s,
        section.epsilon_star,
        exp.angular_impulse_n_m_s(),
        target_modes.len(),
        bench.distributed_damping_n_s,
        motor
    ));
    for (o, name) in ROTOR_NAMES.iter().enumerate() {
        out.record.push(RecordItem::SeriesByTime {
            entity: format!("impulse/{name}/continuous"),
            timeline: "time".into(),
            times_s: times.clone(),
            values: target[o].clone(),
        });
    }
    let mut rows = DampingRows::default();
    let mut responses = Responses::default();
    let ctx = DampingContext {
        bench,
        continuous: &continuous,
        targets: &targets,
        fit_section: &fit_section,
        section: &section,
        reference: reference.as_ref(),
        experiment: exp,
        target: &target,
        motor,
        times: &times,
    };
    for &n in &section.n_dof {
        ctx.fit_chain(n, &mut rows, &mut responses, &mut out)?;
    }
    out.tables.push(rows.table());
    out.tables.push(
        Table::new("impulse_responses")
            .with("n_dof", ColumnData::I64(responses.0))
            .with("method", ColumnData::Str(responses.1))
            .with("time_s", ColumnData::F64(responses.2))
            .with("drive_theta_rad", ColumnData::F64(responses.3))
            .with("rotor2_theta_rad", ColumnData::F64(responses.4))
            .with("rotor1_theta_rad", ColumnData::F64(responses.5)),
    );
    out.tables.push(
        Table::new("impulse_target")
            .with("time_s", ColumnData::F64(times.clone()))
            .with("drive_theta_rad", ColumnData::F64(target[0].clone()))
            .with("rotor2_theta_rad", ColumnData::F64(target[1].clone()))
            .with("rotor1_theta_rad", ColumnData::F64(target[2].clone())),
    );
    Ok(out)
}

/// The impulse response's output rotors.
const ROTOR_NAMES: [&str; 3] = ["drive", "rotor2", "rotor1"];

/// The impulse responses of every damper set: (N, method, t, θ at drive, J2, J1).
#[derive(Default)]
struct Responses(
    Vec<i64>,
    Vec<String>,
    Vec<f64>,
    Vec<f64>,
    Vec<f64>,
    Vec<f64>,
);

/// What the damping fit of one chain needs.
struct DampingContext<'a> {
    bench: &'a crate::bench::Bench,
    continuous: &'a ContinuousModel,
    targets: &'a [f64],
    fit_section: &'a crate::lumped::fit::FrequencyFitSettings,
    section: &'a crate::study::spec::forward_kinds::DampingSection,
    reference: Option<&'a crate::reference::PaperTables>,
    experiment: crate::lumped::damping::ImpulseExperiment,
    target: &'a Vec<Vec<f64>>,
    motor: f64,
    times: &'a [f64],
}

impl DampingContext<'_> {
    /// The dampers of the frequency-fitted N-node chain: the printed ones, the convex modal
    /// fit, the gradient fits free and nonnegative, each with its Φ_obj, definiteness,
    /// stability and impulse response.
    fn fit_chain(
        &self,
        n: usize,
        rows: &mut DampingRows,
        responses: &mut Responses,
        out: &mut StudyOutput,
    ) -> Result<(), Error> {
        use crate::coupled::lumped_max_real_part;
        use crate::lumped::damping::{
            convex_modal_damping_fit, damping_min_eigenvalue, DamperBounds, DampingFit,
        };
        let (ffit, chain) = fitted_chain(self.bench, n, self.targets, self.fit_section)?;
        let problem = DampingFit {
            chain: chain.clone(),
            motor_damping_n_m_s: self.motor,
            n1: ffit.n1,
            experiment: self.experiment,
            target: self.target.clone(),
        };
        let modes_n = self.continuous.modes(&self.targets[..n]);
        let convex = convex_modal_damping_fit(
            &chain,
            &modes_n,
            self.bench.distributed_damping_n_s,
            self.motor,
        )?;
        let c_convex = convex.dampers_n_m_s.clone();
        let status = format!("{:?}", convex.status);
        let mut candidates: Vec<(String, Vec<f64>, u64, String)> = Vec::new();
        if let Some(row) = self
            .reference
            .and_then(|r| r.table5.rows.iter().find(|r| r.n_dof == n))
        {
            candidates.push((
                "paper_table5".into(),
                row.c.clone(),
                row.n_conv,
                "printed".into(),
            ));
        }
        candidates.push((
            "convex_modal".into(),
            c_convex.clone(),
            0,
            format!("clarabel {status}"),
        ));
        let free = problem.fit_gradient(&c_convex, DamperBounds::Free, self.section.max_iterations);
        candidates.push((
            "gradient_free".into(),
            free.c.clone(),
            free.iterations,
            free.termination.clone(),
        ));
        let nonneg = problem.fit_gradient(
            &c_convex,
            DamperBounds::Nonnegative,
            self.section.max_iterations,
        );
        candidates.push((
            "gradient_nonnegative".into(),
            nonneg.c.clone(),
            nonneg.iterations,
            nonneg.termination.clone(),
        ));
        out.counters.insert(
            format!("n{n}_gradient_iterations"),
            free.iterations + nonneg.iterations,
        );
        out.counters.insert(
            format!("n{n}_cost_evaluations"),
            free.cost_evaluations + nonneg.cost_evaluations,
        );
        out.counters.insert(
            format!("n{n}_gradient_evaluations"),
            free.gradient_evaluations + nonneg.gradient_evaluations,
        );
        for (method, c, iters, how) in candidates {
            let phi = problem.phi(&c);
            let min_eig = damping_min_eigenvalue(&chain, &c, self.motor);
            let max_re = lumped_max_real_part(&chain, &c, self.bench);
            let psd = min_eig >= -1e-12 * self.motor.max(1e-12);
            // the rigid rotation is a zero eigenvalue, computed to ~eps·‖A‖ (‖A‖ ~ ω² ~ 1e7 here);
            // 1e-6 1/s is far below the growth rates of the printed dampers (1e-2 1/s)
            let stable = max_re <= 1e-6;
            if method == "paper_table5" && (!psd || !stable) {
                out.notes.push(format!(
                    "N = {n}: the printed Table 5 dampers are not physical: C min eigenvalue {min_eig:.3e}, coupled bench max Re {max_re:.3e} (ERRATA 12)"
                ));
            }
            let response = problem.response(&c);
            for (k, t) in self.times.iter().enumerate() {
                responses.0.push(n as i64);
                responses.1.push(method.to_string());
                responses.2.push(*t);
                responses.3.push(response[0][k]);
                responses.4.push(response[1][k]);
                responses.5.push(response[2][k]);
            }
            for (o, name) in ROTOR_NAMES.iter().enumerate() {
                out.record.push(RecordItem::SeriesByTime {
                    entity: format!("impulse/{name}/n{n}_{method}"),
                    timeline: "time".into(),
                    times_s: self.times.to_vec(),
                    values: response[o].clone(),
                });
            }
            for (k, value) in c.iter().enumerate() {
                rows.push(
                    n,
                    &method,
                    k + 1,
                    *value,
                    phi,
                    psd,
                    stable,
                    min_eig,
                    max_re,
                    iters,
                    &how,
                );
            }
        }

        Ok(())
    }
}

#[derive(Default)]
struct DampingRows {
    n: Vec<i64>,
    method: Vec<String>,
    index: Vec<i64>,
    value: Vec<f64>,
    phi: Vec<f64>,
    psd: Vec<bool>,
    stable: Vec<bool>,
    min_eig: Vec<f64>,
    max_re: Vec<f64>,
    iters: Vec<i64>,
    how: Vec<String>,
}

impl DampingRows {
    #[allow(clippy::too_many_arguments)]
    fn push(
        &mut self,
        n: usize,
        method: &str,
        index: usize,
        value: f64,
        phi: f64,
        psd: bool,
        stable: bool,
        min_eig: f64,
        max_re: f64,
        iters: u64,
        how: &str,
    ) {
        self.n.push(n as i64);
        self.method.push(method.to_string());
        self.index.push(index as i64);
        self.value.push(value);
        self.phi.push(phi);
        self.psd.push(psd);
        self.stable.push(stable);
        self.min_eig.push(min_eig);
        self.max_re.push(max_re);
        self.iters.push(iters as i64);
        self.how.push(how.to_string());
    }

    fn table(self) -> Table {
        Table::new("damping_fit")
            .with("n_dof", ColumnData::I64(self.n))
            .with("method", ColumnData::Str(self.method))
            .with("c_index", ColumnData::I64(self.index))
            .with("c_value", ColumnData::F64(self.value))
            .with("phi_obj", ColumnData::F64(self.phi))
            .with("psd", ColumnData::Bool(self.psd))
            .with("stable", ColumnData::Bool(self.stable))
            .with("c_min_eigenvalue", ColumnData::F64(self.min_eig))
            .with("coupled_max_real_part", ColumnData::F64(self.max_re))
            .with("iterations", ColumnData::I64(self.iters))
            .with("termination", ColumnData::Str(self.how))
    }
}
