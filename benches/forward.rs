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
    use drillprobe::coupled::{CoupledBench, ModalDamping};
    use drillprobe::simulate::{simulate, Clamp, ClampMode, Experiment, IntegratorSettings};
    use drillprobe::study::bench_study::lumped_bench;
    use drillprobe::study::{ChainLayout, FrequencyFitSection, LumpedDamping};
    let experiment =
        Experiment::clamp_test(4.0, 3.0, 1e-3, Some(Clamp::from(1.2, ClampMode::ExactLock)));
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/bench/paper_bench.toml");
    let sel = BenchSelection {
        variant: Some("table3_l1".into()),
        overrides: Default::default(),
    };
    let bench = Bench::load(&path, &sel, None).unwrap();
    let fit = FrequencyFitSection::default();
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
        .0,
        lumped_bench(
            &bench,
            9,
            ChainLayout::Fitted,
            LumpedDamping::Distributed,
            &fit,
        )
        .unwrap()
        .0,
        lumped_bench(
            &bench,
            30,
            ChainLayout::Uniform,
            LumpedDamping::Distributed,
            &fit,
        )
        .unwrap()
        .0,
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

fn estimation(c: &mut Criterion) {
    use drillprobe::study::{runner, Study};
    // the shipped estimate study: 4 unknowns, 3 s of 1 kHz data, fitted N = 9 chain; the
    // study's execute() is timed (convex start, LM fit, uncertainty; no files written)
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("studies/estimate_clamp_4v.toml");
    let study = Study::load(&path).unwrap();
    let out = runner::execute(&study).unwrap();
    eprintln!("estimate_clamp_4v counters: {:?}", out.counters);
    let mut group = c.benchmark_group("estimation");
    group.sample_size(10);
    group.bench_function("estimate_clamp_4v_n9_4_unknowns", |b| {
        b.iter(|| black_box(runner::execute(&study).unwrap()))
    });
    group.finish();
}

fn localization(c: &mut Criterion) {
    use drillprobe::study::{runner, Study};
    // the shipped localization studies (goal: < 10 s each, calibration + screening +
    // refinement + profile + uncertainty); execute() only, no files written
    let mut group = c.benchmark_group("localization");
    group.sample_size(10);
    group.measurement_time(std::time::Duration::from_secs(90));
    for name in ["contact_localization", "contact_localization_seg2"] {
        let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("studies/{name}.toml"));
        let study = Study::load(&path).unwrap();
        let out = runner::execute(&study).unwrap();
        eprintln!("{name} counters: {:?}", out.counters);
        group.bench_function(name, |b| {
            b.iter(|| black_box(runner::execute(&study).unwrap()))
        });
    }
    group.finish();
}

criterion_group!(
    benches,
    continuous,
    lumped,
    clamp_test,
    estimation,
    localization
);
criterion_main!(benches);
