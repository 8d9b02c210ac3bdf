//! Planners for the COLRO problem of eq. 4 (one trait, several solvers).
//!
//! A [`Planner`] takes the [`Problem`] of one UAV at one decision, a seeded
//! stream (for the stochastic solvers) and a warm start (the previous plan,
//! shifted), and returns the plan with its objective and how many objective
//! evaluations it spent. Budgets count evaluations, never wall time, so a
//! seed fixes the plan; the caller (a binary) times the call.
//!
//! Solvers: [`dp::Dp`] (the main one), [`pso::Pso`] (the paper's PSO,
//! eqs. 16–19) and [`exhaustive::Exhaustive`] (the reference optimum for
//! small instances), and [`fixed::Fixed`] (no search: for measuring the
//! rest of a step). Select with `planner.solver` in the launch file;
//! [`from_config`] builds the one asked for.

pub mod dp;
pub mod exhaustive;
pub mod fixed;
pub mod pso;

use crate::config::{PlannerCfg, Solver};
use crate::nbo::{Eval, Plan, Problem};
use crate::rng::Stream;

/// What a planner returns.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Solution {
    pub plan: Plan,
    pub eval: Eval,
    /// Objective evaluations spent (a partial DP stage counts 1/H).
    pub evaluations: u64,
    /// The caller's stop signal (a wall-clock deadline) ended the search
    /// before its budget: `plan` is the best found by then.
    pub cut: bool,
}

/// Which links a planner may choose.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LinkPolicy {
    /// The planner chooses (COLRO).
    Free,
    /// Every available link, every step (centralized).
    AllOn,
    /// No links (no-comm).
    AllOff,
}

impl LinkPolicy {
    /// The constant link mask of a fixed policy, `None` when free.
    pub fn fixed_mask(self, available: u64) -> Option<u64> {
        match self {
            LinkPolicy::Free => None,
            LinkPolicy::AllOn => Some(available),
            LinkPolicy::AllOff => Some(0),
        }
    }
}

pub trait Planner: Send {
    fn name(&self) -> &'static str;
    fn plan(
        &mut self,
        problem: &Problem,
        policy: LinkPolicy,
        rng: &mut Stream,
        warm: Option<&Plan>,
    ) -> Solution;
    /// `plan`, ending early with the best plan so far once `stop()` says so
    /// (the caller's wall-clock deadline: colro reads no clock). A solver
    /// that cannot stop early ignores it and runs its budget out.
    fn plan_within(
        &mut self,
        problem: &Problem,
        policy: LinkPolicy,
        rng: &mut Stream,
        warm: Option<&Plan>,
        stop: &dyn Fn() -> bool,
    ) -> Solution {
        let _ = stop;
        self.plan(problem, policy, rng, warm)
    }
}

/// A stop signal that never fires: the evaluation budgets alone bound the
/// search, and a seed fixes the plan.
pub fn never() -> bool {
    false
}

/// The solver `cfg.solver` names, built from its section
/// (`[planner.dp]`, `[planner.pso]`) and the shared `max-offset`.
pub fn from_config(cfg: &PlannerCfg) -> Box<dyn Planner> {
    match cfg.solver {
        Solver::Dp => Box::new(dp_from_config(cfg)),
        Solver::Pso => Box::new(pso::Pso::from_cfg(&cfg.pso, cfg.max_offset)),
        Solver::Exhaustive => Box::new(exhaustive::Exhaustive::around(dp_from_config(cfg))),
        Solver::Fixed => Box::new(fixed::Fixed),
    }
}

/// `dp` with `cfg`'s settings (also `exhaustive`'s start).
pub fn dp_from_config(cfg: &PlannerCfg) -> dp::Dp {
    dp::Dp::from_cfg(&cfg.dp, cfg.max_offset)
}

/// Test support shared by the solvers' contract tests.
#[cfg(test)]
pub(crate) mod contract {
    use super::Solution;
    use crate::nbo::{Plan, Problem};

    /// `sol` is no worse than either constant link policy (all off, all
    /// available on), with its own centroids or the nominal ones.
    pub fn assert_no_worse_than_constant_links(prob: &Problem, sol: &Solution, what: &str) {
        let h = prob.horizon;
        for mask in [0, prob.available] {
            for base in [sol.plan, Plan::empty()] {
                let e = prob.evaluate(&base.with_links(h, mask));
                assert!(
                    sol.eval.objective <= e.objective + 1e-9,
                    "{what} mask {mask:b}: {} > {}",
                    sol.eval.objective,
                    e.objective
                );
            }
        }
    }
}
