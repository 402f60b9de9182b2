//! Building forward operators from a declarative choice (a study's `[estimator]` or
//! `[truth_model]`): which structure (lumped chain or modal model), how fine, how damped, how
//! tightly integrated. The one place where a chain is fitted and damped for the coupled bench.

use serde::{Deserialize, Serialize};

use crate::bench::Bench;
use crate::continuous::ContinuousModel;
use crate::coupled::{CoupledBench, ModalDamping};
use crate::error::Error;
use crate::lumped::damping::convex_modal_damping_fit;
use crate::lumped::fit::{FrequencyFit, FrequencyFitSettings};
use crate::lumped::LumpedChain;
use crate::numerics::ode::IntegratorSettings;

/// How the chain of a lumped model is laid out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ChainLayout {
    /// Fitted to the continuous frequencies (Table 4).
    #[default]
    Fitted,
    /// Uniform with the half-segment inertia rule.
    Uniform,
}

/// How a lumped chain is damped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum LumpedDamping {
    /// The lumped form of Eq. 23 (dampers to ground, D l × the node's shaft inertia share):
    /// the same physics as the modal model with `modal_damping = "absolute"`.
    #[default]
    Distributed,
    /// Segment dampers from the convex modal damping fit (the paper's §2.3 approach: relative
    /// dampers c_i fitted so the lumped modal damping matches the continuous one).
    ModalFit,
}

/// Which forward structure.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OperatorKind {
    /// A lumped chain.
    Lumped,
    /// The modal model.
    Modal,
    /// A chain that re-meshes around its rubbing contacts (`n_dof` fixed nodes laid out as the
    /// uniform chain, plus one node at each contact; Eq. 23's damping lumped):
    /// [`CoupledBench::contact_chain`].
    ContactChain,
}

/// A forward operator as declared in a study (`[estimator]`, `[truth_model]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OperatorChoice {
    /// Lumped or modal.
    pub operator: OperatorKind,
    /// Chain size (lumped; the fixed nodes of a contact chain).
    #[serde(default = "default_n")]
    pub n_dof: usize,
    /// Chain layout (lumped).
    #[serde(default)]
    pub layout: ChainLayout,
    /// Chain damping (lumped).
    #[serde(default)]
    pub lumped_damping: LumpedDamping,
    /// Number of modes, the rigid mode included (modal).
    #[serde(default = "default_modes")]
    pub modal_modes: usize,
    /// Modal damping.
    #[serde(default)]
    pub modal_damping: ModalDamping,
    /// BDF relative tolerance (the absolute one is 1e-3 of it).
    #[serde(default = "default_rtol")]
    pub rtol: f64,
    /// Relative tolerance of the continuous model's root search (the modes of a modal model,
    /// the frequency targets of a fitted chain).
    #[serde(default = "default_root_tolerance")]
    pub root_tolerance: f64,
    /// BDF step limit per phase (before and after the clamp): a light contact node next to J2
    /// chatters between stick and slip on Ψ2's falling branch, and a fine truth chain needs
    /// millions of steps there (160 nodes, contact 3.9 cm right of J2, rtol 1e-9: 2M steps
    /// reached 1.40 s of the 3 s clamp test).
    #[serde(default = "default_max_steps")]
    pub max_steps: usize,
}

fn default_n() -> usize {
    9
}
fn default_modes() -> usize {
    12
}
fn default_rtol() -> f64 {
    1e-7
}
fn default_root_tolerance() -> f64 {
    1e-14
}
fn default_max_steps() -> usize {
    IntegratorSettings::default().max_steps
}

impl Default for OperatorChoice {
    /// The modal model with 12 modes and Eq. 23's absolute damping, rtol 1e-7.
    fn default() -> Self {
        Self {
            operator: OperatorKind::Modal,
            n_dof: default_n(),
            layout: ChainLayout::default(),
            lumped_damping: LumpedDamping::default(),
            modal_modes: default_modes(),
            modal_damping: ModalDamping::default(),
            rtol: default_rtol(),
            root_tolerance: default_root_tolerance(),
            max_steps: default_max_steps(),
        }
    }
}

impl OperatorChoice {
    /// The coupled bench of this choice on `bench`.
    pub fn build(&self, bench: &Bench) -> Result<CoupledBench, Error> {
        Ok(match self.operator {
            OperatorKind::Lumped => {
                lumped_bench(
                    bench,
                    self.n_dof,
                    self.layout,
                    self.lumped_damping,
                    &FrequencyFitSettings::default(),
                )?
                .model
            }
            OperatorKind::ContactChain => {
                let mut m = CoupledBench::contact_chain(bench, self.n_dof)?;
                m.label = format!("contact_chain_n{}", self.n_dof);
                m
            }
            OperatorKind::Modal => CoupledBench::modal_with_root_tolerance(
                bench,
                self.modal_modes,
                self.modal_damping,
                self.root_tolerance,
            )?,
        })
    }

    /// The converged operator that measures this estimator's model discrepancy: the modal model
    /// with at least 24 modes (twice the estimator's if it is modal, at most 60), with the
    /// estimator's modal damping (absolute for a lumped estimator); for a contact chain the
    /// contact chain with 8 more fixed nodes.
    pub fn discrepancy_reference(&self) -> OperatorChoice {
        if self.operator == OperatorKind::ContactChain {
            // 8 more fixed nodes: a finer mesh is not a better reference next to J2, where a
            // light contact node chatters between stick and slip and the cost grows with the
            // mesh (contact 2.4 cm from J2, 4 V clamp test, rtol 1e-6: 12 fixed nodes 4.0k BDF
            // steps, 20 nodes 51k, 24 nodes 0.33M, 40 nodes 3.6M)
            return OperatorChoice {
                n_dof: self.n_dof + 8,
                ..self.clone()
            };
        }
        OperatorChoice {
            operator: OperatorKind::Modal,
            modal_modes: match self.operator {
                OperatorKind::Lumped | OperatorKind::ContactChain => 24,
                OperatorKind::Modal => (2 * self.modal_modes).clamp(24, 60),
            },
            modal_damping: match self.operator {
                OperatorKind::Lumped | OperatorKind::ContactChain => ModalDamping::Absolute,
                OperatorKind::Modal => self.modal_damping,
            },
            ..self.clone()
        }
    }

    /// Integrator settings: rtol, atol = 1e-3 rtol.
    pub fn settings(&self) -> IntegratorSettings {
        IntegratorSettings {
            rtol: self.rtol,
            atol: self.rtol * 1e-3,
            max_steps: self.max_steps,
            ..Default::default()
        }
    }

    /// Checks the values; the reason names the key (relative to the section).
    pub fn validate(&self) -> Result<(), (String, String)> {
        if !(3..=200).contains(&self.n_dof) {
            return Err(("n_dof".into(), "must lie in 3..=200".into()));
        }
        if !(2..=60).contains(&self.modal_modes) {
            return Err(("modal_modes".into(), "must lie in 2..=60".into()));
        }
        if !(self.rtol > 0.0 && self.rtol < 1e-2) {
            return Err(("rtol".into(), "must lie in (0, 1e-2)".into()));
        }
        if !(self.root_tolerance > 0.0 && self.root_tolerance < 1e-6) {
            return Err(("root_tolerance".into(), "must lie in (0, 1e-6)".into()));
        }
        if !(1_000..=100_000_000).contains(&self.max_steps) {
            return Err(("max_steps".into(), "must lie in 1000..=100000000".into()));
        }
        Ok(())
    }
}

/// A lumped bench with what it was built from.
#[derive(Debug, Clone)]
pub struct LumpedBench {
    /// The coupled bench (labelled `lumped_n<N>_<layout>`).
    pub model: CoupledBench,
    /// The chain.
    pub chain: LumpedChain,
    /// Its segment dampers [N·m·s/rad] (zero for the distributed damping).
    pub dampers_n_m_s: Vec<f64>,
    /// How the damping was obtained.
    pub note: String,
}

/// The best chain of an N-node frequency fit (all starts of `settings`), with its problem.
pub fn fitted_chain(
    bench: &Bench,
    n: usize,
    targets: &[f64],
    settings: &FrequencyFitSettings,
) -> Result<(FrequencyFit, LumpedChain), Error> {
    let fit = FrequencyFit::paper(bench, n, targets, settings.objective)?;
    let chain = fit
        .solve_multistart(
            settings.max_iterations,
            settings.extra_starts,
            settings.seed,
        )
        .remove(0)
        .chain;
    Ok((fit, chain))
}

/// The lumped chain of N nodes, damped as declared: the lumped form of Eq. 23, or segment
/// dampers from the convex modal damping fit.
pub fn lumped_bench(
    bench: &Bench,
    n: usize,
    layout: ChainLayout,
    damping: LumpedDamping,
    fit: &FrequencyFitSettings,
) -> Result<LumpedBench, Error> {
    let continuous = ContinuousModel::from_bench(bench)?;
    let targets = continuous.first_frequencies(n, 1e-15)?.lambdas;
    let chain = match layout {
        ChainLayout::Fitted => fitted_chain(bench, n, &targets, fit)?.1,
        ChainLayout::Uniform => LumpedChain::uniform(bench, n)?,
    };
    let (mut model, dampers, note) = match damping {
        LumpedDamping::Distributed => (
            CoupledBench::lumped_distributed(bench, &chain)?,
            vec![0.0; n - 1],
            "dampers to ground D l x (shaft inertia share) (lumped Eq. 23)".to_string(),
        ),
        LumpedDamping::ModalFit => {
            let fitted = convex_modal_damping_fit(
                &chain,
                &continuous.modes(&targets),
                bench.distributed_damping_n_s,
                bench.reflected_motor_damping_n_m_s_per_rad(),
            )?;
            (
                CoupledBench::lumped(bench, &chain, fitted.dampers_n_m_s.clone())?,
                fitted.dampers_n_m_s.clone(),
                format!(
                    "segment dampers {:?} N m s/rad from the convex modal damping fit ({} clarabel iterations)",
                    fitted.dampers_n_m_s, fitted.iterations
                ),
            )
        }
    };
    model.label = format!(
        "lumped_n{n}_{}",
        match layout {
            ChainLayout::Fitted => "fitted",
            ChainLayout::Uniform => "uniform",
        }
    );
    Ok(LumpedBench {
        model,
        chain,
        dampers_n_m_s: dampers,
        note,
    })
}
