// probe (not shipped): BDF work of the 12-node contact chain per contact position and level
use drillprobe::bench::{Bench, BenchSelection};
use drillprobe::forward::bench::BenchOperator;
use drillprobe::forward::build::{OperatorChoice, OperatorKind};
use drillprobe::forward::ContactOperator;
use drillprobe::simulate::{simulate, Clamp, ClampMode, Experiment};
use std::path::PathBuf;
fn main() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let sel = BenchSelection {
        variant: Some("table3_l1".into()),
        overrides: Default::default(),
    };
    let bench = Bench::load(&root.join("data/bench/paper_bench.toml"), &sel, None).unwrap();
    let experiment =
        Experiment::clamp_test(4.0, 3.0, 1e-3, Some(Clamp::from(1.2, ClampMode::ExactLock)));
    let args: Vec<f64> = std::env::args()
        .skip(1)
        .map(|a| a.parse().unwrap())
        .collect();
    let n = args[0] as usize;
    let rtol = args[1];
    let choice = OperatorChoice {
        operator: OperatorKind::ContactChain,
        n_dof: n,
        rtol,
        ..Default::default()
    };
    for pair in args[2..].chunks(2) {
        let mut op = BenchOperator::new(
            choice.build(&bench).unwrap(),
            experiment.clone(),
            choice.settings(),
        );
        op.add_contact(pair[0], pair[1]);
        let t0 = std::time::Instant::now();
        let tr = simulate(&op.model, &op.experiment, op.settings);
        let dt = t0.elapsed().as_secs_f64();
        println!(
            "x={} T={} {:.4}s steps={} rejected={} newton={} jac={} lu={}",
            pair[0],
            pair[1],
            dt,
            tr.counters.steps,
            tr.counters.rejected_steps,
            tr.counters.newton_iterations,
            tr.counters.jacobian_evaluations,
            tr.counters.linear_solver_setups
        );
    }
}
