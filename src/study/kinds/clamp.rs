//! Study kind `clamp_test` (Fig. 3 and Fig. 4): the coupled bench on lumped chains and on the
//! modal model, a voltage program, the clamp of J1, signals, spectra, energy balance.

use std::f64::consts::PI;

use crate::coupled::experiment::{simulate, Trajectory};
use crate::coupled::CoupledBench;
use crate::error::Error;
use crate::forward::build::lumped_bench;
use crate::numerics::ode::{IntegrationStatus, IntegratorSettings};
use crate::record::{ColumnData, Table};
use crate::study::output::{RecordItem, StudyOutput, XAxis};
use crate::study::spec::forward_kinds::ClampTestSection;
use crate::study::spec::ClampTestSpec;
use crate::study::Study;

/// Fig. 3 and Fig. 4: every declared model (lumped N, modal modes) for every declared R.
pub fn clamp_test(study: &Study, spec: &ClampTestSpec) -> Result<StudyOutput, Error> {
    let fit_section = spec.fit.clone();
    let section = spec.clamp_test.clone();
    let experiment = section.protocol().experiment().map_err(Error::Run)?;
    let resistances = if section.resistance_ohm.is_empty() {
        vec![study.bench()?.armature_resistance_ohm]
    } else {
        section.resistance_ohm.clone()
    };
    let mut out = StudyOutput::default();
    let mut cases = Vec::new();
    for &r in &resistances {
        let mut bench = study.bench()?.clone();
        bench.armature_resistance_ohm = r;
        let suffix = if section.resistance_ohm.is_empty() {
            String::new()
        } else {
            format!("_r{r}")
        };
        for &n in &section.n_dof {
            let built = lumped_bench(
                &bench,
                n,
                section.layout,
                section.lumped_damping,
                &fit_section,
            )?;
            let mut model = built.model;
            out.notes.push(format!("{}: {}", model.label, built.note));
            model.label.push_str(&suffix);
            cases.push(model);
        }
        for &m in &section.modal_modes {
            let mut model = CoupledBench::modal(&bench, m, section.modal_damping)?;
            model.label.push_str(&suffix);
            cases.push(model);
        }
    }
    let settings = IntegratorSettings {
        rtol: section.rtol,
        atol: section.rtol * 1e-2,
        ..Default::default()
    };
    let mut tables = ClampTables::default();
    for model in &mut cases {
        model.energy_accounting = section.energy_accounting;
        let started = std::time::Instant::now();
        let mut experiment = experiment.clone();
        if section.initial_state == crate::study::spec::forward_kinds::InitialStateName::FreeRunning
        {
            let v0 = experiment.voltage.at(0.0);
            let y0 = model.free_running_state(v0).ok_or_else(|| {
                Error::Run(format!(
                    "{}: no free-running state at {v0} V: the voltage cannot break the static friction",
                    model.label
                ))
            })?;
            experiment.initial = crate::coupled::experiment::InitialState::Given(y0);
        }
        let traj = simulate(model, &experiment, settings);
        let elapsed = started.elapsed().as_secs_f64();
        let name = model.label.clone();
        for (key, value) in traj.counters.named() {
            out.counters.insert(format!("{name}_{key}"), value);
        }
        out.notes.push(format!(
            "{name}: {} steps, {} RHS evaluations, {} Jacobians, {} LU factorizations in {:.3} s",
            traj.counters.steps,
            traj.counters.rhs_evaluations,
            traj.counters.jacobian_evaluations,
            traj.counters.linear_solver_setups,
            elapsed
        ));
        if let IntegrationStatus::Failed { time_s, reason } = &traj.status {
            out.failures.push(format!(
                "{name}: the integration stopped at t = {time_s} s ({reason}; {} steps, {} rejected); the samples up to there are kept",
                traj.counters.steps, traj.counters.rejected_steps
            ));
        }
        if let Some(tc) = section.clamp_start_s {
            // R-sensitivity: does the bench start at all before the clamp?
            let (w, _, _) =
                model.speeds(&traj.states[crate::numerics::nearest_index(&traj.times_s, tc)]);
            if w.abs() < 10.0 * model.drive_friction.speed_scale_rad_s {
                out.notes.push(format!(
                    "{name}: the drive is still stuck at the clamp time (|ω| = {w:.2e} rad/s): with R = {} Ω the stall torque n_R k_t v/R = {:.3} N m does not beat the breakaway levels (sum {:.3} N m); correct physics, not a solver problem",
                    model.armature_resistance_ohm,
                    model.gear_ratio * model.torque_constant_n_m_per_a * experiment.voltage.max_abs_v()
                        / model.armature_resistance_ohm,
                    model.drive_friction.level_n_m
                        + model.rotor2_friction.level_n_m
                        + model.rotor1_friction.level_n_m
                ));
            }
        }
        tables.push(model, &traj, &section, &mut out);
        tables.linearized(model)?;
    }
    tables.finish(&mut out);
    Ok(out)
}

#[derive(Default)]
struct ClampTables {
    signals: Vec<(String, Vec<f64>, [Vec<f64>; 6])>,
    summary: SummaryRows,
    peaks: PeakRows,
    spectra: (Vec<String>, Vec<String>, Vec<String>, Vec<f64>, Vec<f64>),
    linear: (Vec<String>, Vec<String>, Vec<i64>, Vec<f64>, Vec<f64>),
    energy: Vec<(String, [f64; 14])>,
}

impl ClampTables {
    fn push(
        &mut self,
        model: &CoupledBench,
        traj: &Trajectory,
        section: &ClampTestSection,
        out: &mut StudyOutput,
    ) {
        let name = model.label.clone();
        let ic = model.current_index();
        let speeds: Vec<(f64, f64, f64)> = traj.states.iter().map(|y| model.speeds(y)).collect();
        let wd: Vec<f64> = speeds.iter().map(|s| s.0).collect();
        let w2: Vec<f64> = speeds.iter().map(|s| s.1).collect();
        let w1: Vec<f64> = speeds.iter().map(|s| s.2).collect();
        let cur: Vec<f64> = traj.states.iter().map(|y| y[ic]).collect();
        for (entity, values) in [
            ("voltage_v", &traj.voltages_v),
            ("current_a", &cur),
            ("drive_speed_rad_s", &wd),
            ("rotor2_speed_rad_s", &w2),
            ("rotor1_speed_rad_s", &w1),
            ("clamp_torque_n_m", &traj.clamp_torque_n_m),
        ] {
            out.record.push(RecordItem::SeriesByTime {
                entity: format!("signals/{entity}/{name}"),
                timeline: "time".into(),
                times_s: traj.times_s.clone(),
                values: values.clone(),
            });
        }
        // the twist θ(x) − θ(0) along the shaft, on the same timeline
        let l = model.shaft_length_m;
        for p in 0..section.twist_points {
            let x = l * p as f64 / (section.twist_points - 1) as f64;
            let shape = model.structure.shape_at(x);
            let n = model.n_coordinates();
            let twist: Vec<f64> = traj
                .states
                .iter()
                .map(|y| shape.dot(&y[..n]) - model.drive.dot(&y[..n]))
                .collect();
            out.record.push(RecordItem::SeriesByTime {
                entity: format!("twist/{name}/x_{x:.3}_m"),
                timeline: "time".into(),
                times_s: traj.times_s.clone(),
                values: twist,
            });
        }
        self.summary.push(
            &name,
            &traj.times_s,
            section.clamp_start_s,
            &[
                ("drive_speed_rad_s", &wd),
                ("rotor1_speed_rad_s", &w1),
                ("current_a", &cur),
            ],
        );
        // Fig. 4: spectra of drive and J1 speed, whole record and either side of the clamp
        let tc = section.clamp_start_s.unwrap_or(f64::INFINITY);
        for (signal, values) in [("drive_speed_rad_s", &wd), ("rotor1_speed_rad_s", &w1)] {
            for segment in ["whole", "before_clamp", "after_clamp"] {
                let keep = |t: f64| match segment {
                    "before_clamp" => t <= tc,
                    "after_clamp" => t > tc,
                    _ => true,
                };
                let seg: Vec<f64> = traj
                    .times_s
                    .iter()
                    .zip(values.iter())
                    .filter(|(t, _)| keep(**t))
                    .map(|(_, v)| *v)
                    .collect();
                if seg.len() < 16 {
                    continue;
                }
                let (f, a) =
                    crate::signal::amplitude_spectrum(&seg, section.sample_s, &section.spectrum);
                for (rank, (pf, pa)) in crate::signal::peaks(&f, &a, 5).into_iter().enumerate() {
                    self.peaks
                        .push(&name, signal, segment, rank as i64 + 1, pf, pa);
                }
                // keep the table small: the band up to 20 Hz holds the bench's low modes
                let band: Vec<(f64, f64)> = f
                    .iter()
                    .zip(&a)
                    .filter(|(fk, _)| **fk <= 20.0)
                    .map(|(x, y)| (*x, *y))
                    .collect();
                out.record.push(RecordItem::Curve {
                    entity: format!("spectra/{signal}/{segment}/{name}"),
                    label: format!("{name} {signal} {segment}"),
                    x_axis: XAxis::FREQUENCY_MHZ,
                    xs: band.iter().map(|b| b.0).collect(),
                    ys: band.iter().map(|b| b.1).collect(),
                });
                for (fk, ak) in band {
                    self.spectra.0.push(name.clone());
                    self.spectra.1.push(signal.to_string());
                    self.spectra.2.push(segment.to_string());
                    self.spectra.3.push(fk);
                    self.spectra.4.push(ak);
                }
            }
        }
        if model.energy_accounting {
            let (y0, y1) = (&traj.states[0], traj.states.last().expect("one sample"));
            let (e0, e1) = (model.energy(y0), model.energy(y1));
            self.energy.push((
                name.clone(),
                [
                    e1.electrical_input_j,
                    e1.resistive_loss_j,
                    e1.magnetic_j - e0.magnetic_j,
                    e1.back_emf_work_j,
                    e1.motor_mechanical_work_j,
                    e1.viscous_loss_j,
                    e1.friction_loss_j,
                    e1.brake_loss_j,
                    traj.clamp_impact_loss_j,
                    e1.site_torque_work_j,
                    e1.kinetic_j - e0.kinetic_j,
                    e1.elastic_j - e0.elastic_j,
                    0.0,
                    0.0,
                ],
            ));
            let row = &mut self.energy.last_mut().expect("pushed").1;
            row[12] = row[0] - row[1] - row[2] - row[3];
            row[13] = row[4] + row[9] - row[5] - row[6] - row[7] - row[8] - row[10] - row[11];
        }
        self.signals.push((
            name,
            traj.times_s.clone(),
            [
                traj.voltages_v.clone(),
                cur,
                wd,
                w2,
                w1,
                traj.clamp_torque_n_m.clone(),
            ],
        ));
    }

    fn linearized(&mut self, model: &CoupledBench) -> Result<(), Error> {
        for (state, lock) in [("free", false), ("rotor1_locked", true)] {
            let ev = model.linearized_eigenvalues(lock)?;
            let mut freqs: Vec<(f64, f64)> = ev
                .iter()
                .filter(|z| z.im > 1e-9)
                .map(|z| (z.im / (2.0 * PI), -z.re))
                .collect();
            freqs.sort_by(|a, b| a.0.total_cmp(&b.0));
            for (rank, (fz, decay)) in freqs.into_iter().take(3).enumerate() {
                self.linear.0.push(model.label.clone());
                self.linear.1.push(state.to_string());
                self.linear.2.push(rank as i64 + 1);
                self.linear.3.push(fz);
                self.linear.4.push(decay);
            }
        }
        Ok(())
    }

    fn finish(self, out: &mut StudyOutput) {
        let mut cols: [Vec<f64>; 7] = Default::default();
        let mut models = Vec::new();
        for (name, t, sig) in self.signals {
            models.extend(std::iter::repeat_n(name, t.len()));
            cols[0].extend(t);
            for (k, s) in sig.into_iter().enumerate() {
                cols[k + 1].extend(s);
            }
        }
        let [t, v, i, wd, w2, w1, tc] = cols;
        out.tables.push(
            Table::new("signals")
                .with("model", ColumnData::Str(models))
                .with("time_s", ColumnData::F64(t))
                .with("voltage_v", ColumnData::F64(v))
                .with("current_a", ColumnData::F64(i))
                .with("drive_speed_rad_s", ColumnData::F64(wd))
                .with("rotor2_speed_rad_s", ColumnData::F64(w2))
                .with("rotor1_speed_rad_s", ColumnData::F64(w1))
                .with("clamp_torque_n_m", ColumnData::F64(tc)),
        );
        out.tables.push(self.summary.table());
        let (m, s, g, f, a) = self.spectra;
        out.tables.push(
            Table::new("spectra")
                .with("model", ColumnData::Str(m))
                .with("signal", ColumnData::Str(s))
                .with("segment", ColumnData::Str(g))
                .with("freq_hz", ColumnData::F64(f))
                .with("amplitude", ColumnData::F64(a)),
        );
        out.tables.push(self.peaks.table());
        let (m, s, r, f, d) = self.linear;
        out.tables.push(
            Table::new("linearized_frequencies")
                .with("model", ColumnData::Str(m))
                .with("state", ColumnData::Str(s))
                .with("rank", ColumnData::I64(r))
                .with("freq_hz", ColumnData::F64(f))
                .with("decay_rate_per_s", ColumnData::F64(d)),
        );
        if !self.energy.is_empty() {
            const NAMES: [&str; 14] = [
                "electrical_input_j",
                "resistive_loss_j",
                "magnetic_energy_change_j",
                "back_emf_work_j",
                "motor_mechanical_work_j",
                "viscous_loss_j",
                "friction_loss_j",
                "brake_loss_j",
                "clamp_impact_loss_j",
                "site_torque_work_j",
                "kinetic_energy_change_j",
                "elastic_energy_change_j",
                "electrical_residual_j",
                "mechanical_residual_j",
            ];
            let mut table = Table::new("energy_balance").with(
                "model",
                ColumnData::Str(self.energy.iter().map(|e| e.0.clone()).collect()),
            );
            for (k, name) in NAMES.iter().enumerate() {
                table = table.with(
                    *name,
                    ColumnData::F64(self.energy.iter().map(|e| e.1[k]).collect()),
                );
            }
            out.tables.push(table);
        }
    }
}

#[derive(Default)]
struct PeakRows {
    model: Vec<String>,
    signal: Vec<String>,
    segment: Vec<String>,
    rank: Vec<i64>,
    freq: Vec<f64>,
    amp: Vec<f64>,
}

impl PeakRows {
    fn push(&mut self, model: &str, signal: &str, segment: &str, rank: i64, freq: f64, amp: f64) {
        self.model.push(model.to_string());
        self.signal.push(signal.to_string());
        self.segment.push(segment.to_string());
        self.rank.push(rank);
        self.freq.push(freq);
        self.amp.push(amp);
    }

    fn table(self) -> Table {
        Table::new("spectral_peaks")
            .with("model", ColumnData::Str(self.model))
            .with("signal", ColumnData::Str(self.signal))
            .with("segment", ColumnData::Str(self.segment))
            .with("rank", ColumnData::I64(self.rank))
            .with("freq_hz", ColumnData::F64(self.freq))
            .with("amplitude", ColumnData::F64(self.amp))
    }
}

#[derive(Default)]
struct SummaryRows {
    model: Vec<String>,
    quantity: Vec<String>,
    before_clamp: Vec<Option<f64>>,
    final_value: Vec<f64>,
    peak_to_peak: Vec<f64>,
}

impl SummaryRows {
    fn push(
        &mut self,
        model: &str,
        times: &[f64],
        clamp: Option<f64>,
        signals: &[(&str, &Vec<f64>)],
    ) {
        for (q, v) in signals {
            // "steady before the clamp": the mean over the 0.2 s before it
            let before = clamp.map(|tc| {
                let sel: Vec<f64> = times
                    .iter()
                    .zip(v.iter())
                    .filter(|(t, _)| **t > tc - 0.2 && **t <= tc)
                    .map(|(_, x)| *x)
                    .collect();
                sel.iter().sum::<f64>() / sel.len().max(1) as f64
            });
            let (lo, hi) = v
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                    (a.min(*x), b.max(*x))
                });
            self.model.push(model.to_string());
            self.quantity.push(q.to_string());
            self.before_clamp.push(before);
            self.final_value.push(*v.last().unwrap_or(&f64::NAN));
            self.peak_to_peak.push(hi - lo);
        }
    }

    fn table(self) -> Table {
        Table::new("summary")
            .with("model", ColumnData::Str(self.model))
            .with("quantity", ColumnData::Str(self.quantity))
            .with("mean_before_clamp", ColumnData::OptF64(self.before_clamp))
            .with("final", ColumnData::F64(self.final_value))
            .with("peak_to_peak", ColumnData::F64(self.peak_to_peak))
    }
}
