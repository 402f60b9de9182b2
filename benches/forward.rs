//! Forward-operator benchmarks (criterion): the continuous model's root search and mode
//! evaluation on the paper's bench.

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{criterion_group, criterion_main, Criterion};
use drillprobe::bench::{Bench, BenchSelection};
use drillprobe::continuous::ContinuousModel;

fn paper_model() -> ContinuousModel {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/bench/paper_bench.toml");
    let sel = BenchSelection {
        variant: Some("table3_l1".into()),
        overrides: Default::default(),
    };
    ContinuousModel::from_bench(&Bench::load(&path, &sel, None).unwrap()).unwrap()
}

fn continuous(c: &mut Criterion) {
    let model = paper_model();
    c.bench_function("continuous/all_roots_below_25", |b| {
        b.iter(|| black_box(model.natural_frequencies(black_box(25.0), 1e-14).unwrap()))
    });
    let spectrum = model.natural_frequencies(25.0, 1e-14).unwrap();
    c.bench_function("continuous/modes_from_roots", |b| {
        b.iter(|| black_box(model.modes(&spectrum.lambdas)))
    });
    let modes = model.modes(&spectrum.lambdas);
    c.bench_function("continuous/evaluate_10_modes_at_244_points", |b| {
        b.iter(|| {
            let mut acc = 0.0;
            for j in 0..modes.len() {
                for i in 0..244 {
                    acc += modes.value(j, black_box(i as f64 / 243.0));
                }
            }
            black_box(acc)
        })
    });
}

fn lumped(c: &mut Criterion) {
    use drillprobe::lumped::fit::{FrequencyFit, FrequencyObjective};
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/bench/paper_bench.toml");
    let sel = BenchSelection {
        variant: Some("table3_l1".into()),
        overrides: Default::default(),
    };
    let bench = Bench::load(&path, &sel, None).unwrap();
    let model = ContinuousModel::from_bench(&bench).unwrap();
    let targets = model.first_frequencies(9, 1e-15).unwrap().lambdas;
    let fit = FrequencyFit::paper(&bench, 9, &targets, FrequencyObjective::Paper).unwrap();
    // one start from the paper's initial layout (§2.2.3, ERRATA 13), both LM phases
    c.bench_function("lumped/frequency_fit_n9_from_paper_start", |b| {
        b.iter(|| black_box(fit.solve(500)))
    });
    let chain = drillprobe::lumped::LumpedChain::paper_initial(&bench, 9).unwrap();
    c.bench_function("lumped/eigen_n9", |b| {
        b.iter(|| black_box(chain.eigen().unwrap()))
    });
}

fn clamp_test(c: &mut Criterion) {
    use drillprobe::coupled::experiment::{simulate, Clamp, ClampMode, Experiment};
    use drillprobe::coupled::{CoupledBench, ModalDamping};
    use drillprobe::forward::build::{lumped_bench, ChainLayout, LumpedDamping};
    use drillprobe::lumped::fit::FrequencyFitSettings;
    use drillprobe::numerics::ode::IntegratorSettings;
    let experiment =
        Experiment::clamp_test(4.0, 3.0, 1e-3, Some(Clamp::from(1.2, ClampMode::ExactLock)));
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/bench/paper_bench.toml");
    let sel = BenchSelection {
        variant: Some("table3_l1".into()),
        overrides: Default::default(),
    };
    let bench = Bench::load(&path, &sel, None).unwrap();
    let fit = FrequencyFitSettings::default();
    let mut group = c.benchmark_group("clamp_test_3s_rtol1e-8");
    group.sample_size(20);
    // the study's models: fitted chains with dampers from the convex modal fit (N = 30 uniform:
    // the frequency fit of 30 nodes is not what is timed here), and the modal model
    let models = [
        lumped_bench(
            &bench,
            3,
            ChainLayout::Fitted,
            LumpedDamping::Distributed,
            &fit,
        )
        .unwrap()
        .model,
        lumped_bench(
            &bench,
            9,
            ChainLayout::Fitted,
            LumpedDamping::Distributed,
            &fit,
        )
        .unwrap()
        .model,
        lumped_bench(
            &bench,
            30,
            ChainLayout::Uniform,
            LumpedDamping::Distributed,
            &fit,
        )
        .unwrap()
        .model,
        CoupledBench::modal(&bench, 12, ModalDamping::ElasticOnly).unwrap(),
    ];
    for model in models {
        let traj = simulate(&model, &experiment, IntegratorSettings::default());
        eprintln!("{}: {:?}", model.label, traj.counters);
        group.bench_function(model.label.clone(), |b| {
            b.iter(|| black_box(simulate(&model, &experiment, IntegratorSettings::default())))
        });
    }
    group.finish();
}

/// The shipped estimation's inputs, built without the study runner: the paper bench, the
/// 4 V clamp test, the fitted N = 9 estimator and its modal-24 discrepancy reference, the data
/// of `clamp_4v_n40_seed1.csv`, four unknowns.
fn estimation_inputs() -> (
    drillprobe::forward::bench::BenchOperator,
    drillprobe::forward::bench::BenchOperator,
    drillprobe::measurement::MeasuredData,
    Vec<drillprobe::forward::Unknown<drillprobe::coupled::parameters::BenchParameter>>,
) {
    use drillprobe::coupled::experiment::{Clamp, ClampMode, Experiment};
    use drillprobe::coupled::parameters::BenchParameter as P;
    use drillprobe::forward::bench::BenchOperator;
    use drillprobe::forward::build::{ChainLayout, LumpedDamping, OperatorChoice, OperatorKind};
    use drillprobe::forward::{Channel, Unknown};
    use drillprobe::measurement::{MeasuredData, Measurement};
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let sel = BenchSelection {
        variant: Some("table3_l1".into()),
        overrides: Default::default(),
    };
    let bench = Bench::load(&root.join("data/bench/paper_bench.toml"), &sel, None).unwrap();
    let experiment =
        Experiment::clamp_test(4.0, 3.0, 1e-3, Some(Clamp::from(1.2, ClampMode::ExactLock)));
    let choice = OperatorChoice {
        operator: OperatorKind::Lumped,
        n_dof: 9,
        layout: ChainLayout::Fitted,
        lumped_damping: LumpedDamping::Distributed,
        modal_modes: 12,
        modal_damping: Default::default(),
        rtol: 1e-7,
        root_tolerance: 1e-14,
        ..OperatorChoice::default()
    };
    let reference = choice.discrepancy_reference();
    let op = BenchOperator::new(
        choice.build(&bench).unwrap(),
        experiment.clone(),
        choice.settings(),
    );
    let reference = BenchOperator::new(
        reference.build(&bench).unwrap(),
        experiment,
        reference.settings(),
    );
    let m = Measurement::read(&root.join("data/measurements/clamp_4v_n40_seed1.csv")).unwrap();
    let data = MeasuredData::new(&m, |c| match c {
        Channel::Current => 0.005,
        Channel::DriveSpeed => 0.01,
        _ => unreachable!("a bench file"),
    })
    .unwrap();
    let u = |parameter, initial, lower, upper| Unknown {
        parameter,
        initial,
        lower,
        upper,
    };
    let unknowns = vec![
        u(P::ArmatureResistanceOhm, 1.0, 0.1, 10.0),
        u(P::DriveFrictionNm, 2.1678, 0.1, 10.0),
        u(P::Rotor1FrictionNm, 0.0256, 1e-4, 1.0),
        u(P::Rotor2FrictionNm, 0.0071, 1e-4, 1.0),
    ];
    (op, reference, data, unknowns)
}

fn estimation(c: &mut Criterion) {
    use drillprobe::inverse::{estimate, EstimationSettings};
    // inverse problem I as the library function: convex start, LM fit, intervals
    let (op, reference, data, unknowns) = estimation_inputs();
    let settings = EstimationSettings::default();
    let report = estimate(
        &op,
        Some(&reference),
        data.clone(),
        unknowns.clone(),
        &settings,
    );
    eprintln!(
        "estimation: {} in {:.2} s, {:?}",
        report.fit.status, report.wall_seconds, report.counts
    );
    let mut group = c.benchmark_group("estimation");
    group.sample_size(10);
    group.bench_function("estimate_clamp_4v_n9_4_unknowns", |b| {
        b.iter(|| {
            black_box(estimate(
                &op,
                Some(&reference),
                data.clone(),
                unknowns.clone(),
                &settings,
            ))
        })
    });
    group.finish();
}

fn localization(c: &mut Criterion) {
    use drillprobe::coupled::parameters::BenchParameter as P;
    use drillprobe::forward::bench::BenchOperator;
    use drillprobe::forward::Channel;
    use drillprobe::inverse::localization::{localize, Calibration};
    use drillprobe::measurement::{MeasuredData, Measurement};
    // inverse problem II as the library function, on the shipped data of both segments, with
    // the estimator and the settings of studies/contact_localization.toml (the 12-node contact
    // chain and its 20-node discrepancy reference; the three bearings calibrated on a
    // contact-free run and held)
    let shipped = drillprobe::study::Study::load(
        &PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("studies/contact_localization.toml"),
    )
    .unwrap();
    let drillprobe::study::spec::StudySpec::ContactLocalization(shipped) = shipped.spec else {
        panic!("studies/contact_localization.toml is a contact_localization study")
    };
    let (lumped, _, calibration_data, unknowns) = estimation_inputs();
    let choice = shipped
        .plant
        .estimator
        .clone()
        .expect("studies/contact_localization.toml has an [estimator]");
    let sel = BenchSelection {
        variant: Some("table3_l1".into()),
        overrides: Default::default(),
    };
    let bench = Bench::load(
        &PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/bench/paper_bench.toml"),
        &sel,
        None,
    )
    .unwrap();
    let op = BenchOperator::new(
        choice.build(&bench).unwrap(),
        lumped.experiment.clone(),
        choice.settings(),
    );
    let rc = choice.discrepancy_reference();
    let reference = BenchOperator::new(
        rc.build(&bench).unwrap(),
        lumped.experiment.clone(),
        rc.settings(),
    );
    let settings = shipped.localization;
    let mut group = c.benchmark_group("localization");
    group.sample_size(10);
    group.measurement_time(std::time::Duration::from_secs(60));
    for (name, file) in [
        ("contact_localization", "contact_seg1_seed11.csv"),
        ("contact_localization_seg2", "contact_seg2_seed12.csv"),
    ] {
        let m = Measurement::read(
            &PathBuf::from(env!("CARGO_MANIFEST_DIR"))
                .join("data/measurements")
                .join(file),
        )
        .unwrap();
        let sigma = |c: Channel| match c {
            Channel::Current => 0.005,
            Channel::DriveSpeed => 0.01,
            _ => unreachable!("a bench file"),
        };
        let data = MeasuredData::new(&m, sigma).unwrap();
        let run = || {
            localize(
                &op,
                Some(&reference),
                data.clone(),
                unknowns.clone(),
                Some(Calibration {
                    data: calibration_data.clone(),
                    held: vec![P::Rotor1FrictionNm, P::Rotor2FrictionNm, P::DriveFrictionNm],
                }),
                &settings,
                &|_| {},
            )
        };
        let report = run();
        eprintln!(
            "{name}: best {:?}, {:?}, {:?}",
            report.best().map(|c| c.position_m),
            report.counts,
            report.seconds
        );
        group.bench_function(name, |b| b.iter(|| black_box(run())));
    }
    group.finish();
}

/// Well B (issue 16): the exact frequencies, and 120 s of the stick-slip start-up: the string
/// file's model form with 80 and 160 elements, Tsitouras 4(5) against BDF at the shipped
/// tolerances (rtol 1e-9, atol 1e-8); the reference's form (Kelvin–Voigt 2 ms, regularization
/// 3 mrad/s: `studies/field/well_b_stick_slip_reference.toml`) on its converged 80-element mesh
/// with all friction implicit (rtol 1e-4), the speed goal's case, and BDF at 1e-7.
fn field_string(c: &mut Criterion) {
    use drillprobe::drillstring::chain::StringChain;
    use drillprobe::drillstring::dynamics::StringDynamics;
    use drillprobe::drillstring::exact::{ExactString, TopCondition};
    use drillprobe::drillstring::record::{BhaConvention, StringRecord};
    use drillprobe::drillstring::setpoint::SetpointProgram;
    use drillprobe::numerics::ode::{IntegratorSettings, OdeMethod};
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/strings/well_b.toml");
    let (record, doc) = StringRecord::load(&path).unwrap();
    let well = record.build(&doc, BhaConvention::Sections, None).unwrap();
    let exact = ExactString::new(&well, TopCondition::FreeWithTopDrive).unwrap();
    c.bench_function("field/well_b_exact_first_4_frequencies", |b| {
        b.iter(|| black_box(exact.first_frequencies(5, 1e-12).unwrap()))
    });
    let mut group = c.benchmark_group("field/well_b_stick_slip_120s");
    group.sample_size(10);
    for (elements, method, name) in [
        (80, OdeMethod::Tsit45, "80_elements_tsit45"),
        (80, OdeMethod::Bdf, "80_elements_bdf"),
        (160, OdeMethod::Tsit45, "160_elements_tsit45"),
    ] {
        let dynamics = StringDynamics::new(
            StringChain::new(&well, elements).unwrap(),
            well.top_drive,
            well.wall_friction,
            SetpointProgram::ramp(well.top_drive.setpoint_rad_s, 10.0),
        )
        .unwrap();
        let settings = IntegratorSettings {
            rtol: 1e-9,
            atol: 1e-8,
            method,
            ..Default::default()
        };
        group.bench_function(name, |b| {
            b.iter(|| black_box(dynamics.simulate(None, 120.0, 0.01, settings)))
        });
    }
    reference_form_stick_slip(&mut group, &well);
    group.finish();
    // the localization's forward operator: a 10 s start-up to 100 rpm with a tight spot at
    // 1200 m, surface torque and speed with sensitivities to its depth and level, on the
    // 120-element chain and on the modal operator (24 and 48 modes, quadrature on 120)
    use drillprobe::drillstring::parameters::StringParameter as P;
    use drillprobe::drillstring::TightSpot;
    use drillprobe::forward::string::{StringBasis, StringOperator};
    use drillprobe::forward::{Channel, ForwardOperator};
    let times: Vec<f64> = (0..=200).map(|k| 0.05 * k as f64).collect();
    let mut group = c.benchmark_group("field/tight_spot_startup_10s_sensitivities");
    group.sample_size(10);
    // 2 kN·m (the shipped localization) and 3.8 kN·m (the slowest Monte Carlo cases: a spot that
    // sticks for the first seconds); Tsit45 at atol 1e-8 against the IMEX method at 1e-6, as
    // the field localization studies run them
    for (level, basis, method, atol, name) in [
        (
            2000.0,
            StringBasis::Chain,
            OdeMethod::Tsit45,
            1e-8,
            "2kNm_chain_120_tsit45",
        ),
        (
            2000.0,
            StringBasis::Chain,
            OdeMethod::Imex,
            1e-6,
            "2kNm_chain_120_imex",
        ),
        (
            2000.0,
            StringBasis::Modal { modes: 24 },
            OdeMethod::Tsit45,
            1e-8,
            "2kNm_modal_24_q120",
        ),
        (
            2000.0,
            StringBasis::Modal { modes: 48 },
            OdeMethod::Tsit45,
            1e-8,
            "2kNm_modal_48_q120",
        ),
        (
            3800.0,
            StringBasis::Chain,
            OdeMethod::Tsit45,
            1e-8,
            "3.8kNm_chain_120_tsit45",
        ),
        (
            3800.0,
            StringBasis::Chain,
            OdeMethod::Imex,
            1e-6,
            "3.8kNm_chain_120_imex",
        ),
    ] {
        let mut spotted = well.clone();
        spotted.tight_spots = vec![TightSpot {
            measured_depth_m: 1200.0,
            level_n_m: level,
        }];
        let settings = IntegratorSettings {
            rtol: 1e-6,
            atol,
            method,
            ..Default::default()
        };
        let mut op = StringOperator::new(
            spotted,
            120,
            SetpointProgram {
                points: vec![(0.0, 0.0), (2.0, 100.0 * std::f64::consts::PI / 30.0)],
            },
            settings,
            times.clone(),
        );
        op.basis = basis;
        group.bench_function(name, |b| {
            b.iter(|| {
                black_box(
                    op.predict_with_sensitivities(
                        &[Channel::SurfaceTorque, Channel::SurfaceSpeed],
                        &[P::TightSpotDepth(0), P::TightSpotLevel(0)],
                    )
                    .unwrap(),
                )
            })
        });
    }
    group.finish();
}

/// One forward solve of the localization's estimator, the 12-node contact chain (25 states),
/// and of its finer reference, the 20-node chain (43 states); contact at 1.0 m, 0.05 N·m; 4 V
/// clamp test, 3 s, rtol 1e-6; plain and with the three sensitivities of a free refinement
/// (x_c, T_c0, R): the banded LU (the default at these sizes), nalgebra's dense LU and faer's
/// sparse LU (the default above 48 states).
fn contact_chain_solve(c: &mut Criterion) {
    use drillprobe::coupled::experiment::{
        simulate, simulate_with_sensitivities, Clamp, ClampMode, Experiment,
    };
    use drillprobe::coupled::parameters::BenchParameter as P;
    use drillprobe::coupled::{ContactFriction, CoupledBench};
    use drillprobe::numerics::ode::IntegratorSettings;
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/bench/paper_bench.toml");
    let sel = BenchSelection {
        variant: Some("table3_l1".into()),
        overrides: Default::default(),
    };
    let bench = Bench::load(&path, &sel, None).unwrap();
    let experiment =
        Experiment::clamp_test(4.0, 3.0, 1e-3, Some(Clamp::from(1.2, ClampMode::ExactLock)));
    let params = [
        P::ContactPositionM(0),
        P::ContactLevelNm(0),
        P::ArmatureResistanceOhm,
    ];
    for n_fixed in [12, 20] {
        let mut model = CoupledBench::contact_chain(&bench, n_fixed).unwrap();
        model.add_contact(
            "contact",
            ContactFriction::always_active(1.0, bench.bearing_friction(0.05)),
        );
        let mut group =
            c.benchmark_group(format!("contact_chain_n{n_fixed}_clamp_test_3s_rtol1e-6"));
        group.sample_size(20);
        for (name, sparse_above_states, banded_lu) in [
            ("banded", Some(48), true),
            ("dense", Some(48), false),
            ("sparse", Some(1), true),
        ] {
            let settings = IntegratorSettings {
                rtol: 1e-6,
                atol: 1e-9,
                sparse_above_states,
                banded_lu,
                ..Default::default()
            };
            group.bench_function(format!("plain_{name}"), |b| {
                b.iter(|| black_box(simulate(&model, &experiment, settings)))
            });
            group.bench_function(format!("3_sensitivities_{name}"), |b| {
                b.iter(|| {
                    black_box(simulate_with_sensitivities(
                        &model,
                        &experiment,
                        &params,
                        settings,
                    ))
                })
            });
        }
        group.finish();
    }
}

/// 120 s of Well B's stick-slip start-up in the reference's form (Kelvin–Voigt 2 ms,
/// regularization 3 mrad/s) on its converged 80-element mesh: all friction implicit at
/// rtol 1e-4 (the speed goal's case), and BDF at 1e-7.
fn reference_form_stick_slip(
    group: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    well: &drillprobe::drillstring::DrillString,
) {
    use drillprobe::drillstring::chain::StringChain;
    use drillprobe::drillstring::dynamics::StringDynamics;
    use drillprobe::drillstring::setpoint::SetpointProgram;
    use drillprobe::numerics::ode::{IntegratorSettings, OdeMethod};
    let reference_form = drillprobe::drillstring::ModelForm {
        kelvin_voigt_s: Some(0.002),
        external_damping_rate_per_s: Some(0.0),
        regularization_speed_rad_s: Some(0.003),
    }
    .apply(well)
    .unwrap();
    for (method, tol, name) in [
        (
            OdeMethod::ImexWall,
            1e-4,
            "reference_form_80_elements_imex_wall",
        ),
        (OdeMethod::Bdf, 1e-7, "reference_form_80_elements_bdf"),
    ] {
        let dynamics = StringDynamics::new(
            StringChain::new(&reference_form, 80).unwrap(),
            reference_form.top_drive,
            reference_form.wall_friction,
            SetpointProgram::ramp(reference_form.top_drive.setpoint_rad_s, 10.0),
        )
        .unwrap();
        let settings = IntegratorSettings {
            rtol: tol,
            atol: tol,
            method,
            ..Default::default()
        };
        group.bench_function(name, |b| {
            b.iter(|| black_box(dynamics.simulate(None, 120.0, 0.01, settings)))
        });
    }
}

/// Sequential detection of two contacts (issue 33) on `studies/several_contacts.toml`: the
/// record (80-node truth, noise) is made once per iteration by the study, the time measured is
/// the localization's alone (the count table's seconds: the first run, the search for each
/// further contact with its joint refit, the joint intervals); goal < 10 s.
fn several_contacts(c: &mut Criterion) {
    use drillprobe::study::plant::bench::BenchPlant;
    let study = drillprobe::study::Study::load(
        &PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("studies/several_contacts.toml"),
    )
    .unwrap();
    let drillprobe::study::spec::StudySpec::ContactLocalization(spec) = &study.spec else {
        panic!("studies/several_contacts.toml is a contact_localization study")
    };
    let localization_seconds = || -> f64 {
        let out = drillprobe::study::kinds::localization::run::<BenchPlant>(&study, spec).unwrap();
        let t = out
            .tables
            .iter()
            .find(|t| t.name == "contact_count")
            .unwrap();
        match &t.columns.iter().find(|(n, _)| n == "seconds").unwrap().1 {
            drillprobe::record::ColumnData::F64(v) => v.iter().sum(),
            _ => unreachable!("seconds are numbers"),
        }
    };
    let mut group = c.benchmark_group("several_contacts");
    group.sample_size(10);
    group.measurement_time(std::time::Duration::from_secs(120));
    group.bench_function("two_contacts", |b| {
        b.iter_custom(|iters| {
            (0..iters)
                .map(|_| std::time::Duration::from_secs_f64(localization_seconds()))
                .sum()
        })
    });
    group.finish();
}

/// The UFRJ rig operator on a 4 s window at 1 kHz in stick-slip (a synthetic input: the real
/// record is not shipped): a plain solve and one with sensitivities to all 8 parameters.
fn rig(c: &mut Criterion) {
    use drillprobe::forward::rig::RigOperator;
    use drillprobe::forward::{Channel, ForwardOperator};
    use drillprobe::rig::identify::rig_integrator;
    use drillprobe::rig::{RigInput, RigModel, RigParameter};
    use std::sync::Arc;
    let t: Vec<f64> = (0..4000).map(|k| k as f64 * 1e-3).collect();
    let top = t
        .iter()
        .map(|t| 2.5 + 2.2 * (2.0 * std::f64::consts::PI * 1.5 * t).sin())
        .collect();
    let w = t
        .iter()
        .map(|t| 500.0 + 60.0 * (2.0 * std::f64::consts::PI * 0.7 * t).sin())
        .collect();
    let input = RigInput {
        time_s: Arc::new(t),
        top_speed_rad_s: Arc::new(top),
        weight_on_bit_n: Arc::new(w),
    };
    let model = RigModel {
        shaft_stiffness_n_m_per_rad: 2.5,
        bit_inertia_kg_m2: 0.003,
        shaft_damping_n_m_s_per_rad: 0.05,
        friction_radius_m: 0.005,
        dynamic_ratio: 0.6,
        threshold_speed_rad_s: 1.5,
        regularization_speed_rad_s: 0.05,
        bit_viscous_damping_n_m_s_per_rad: 0.002,
    };
    let op = RigOperator::new(model, input, 2.5, 2.4, rig_integrator());
    let mut group = c.benchmark_group("rig");
    group.sample_size(20);
    group.bench_function("plain_4s_window", |b| {
        b.iter(|| black_box(op.predict(&Channel::RIG).unwrap()))
    });
    group.bench_function("8_sensitivities_4s_window", |b| {
        b.iter(|| {
            black_box(
                op.predict_with_sensitivities(&Channel::RIG, &RigParameter::ALL)
                    .unwrap(),
            )
        })
    });
    group.finish();
}

criterion_group!(
    benches,
    rig,
    several_contacts,
    field_string,
    continuous,
    lumped,
    clamp_test,
    contact_chain_solve,
    estimation,
    localization
);
criterion_main!(benches);
