//! The parameters of Method A: the GA (`[task.ga]`) and the variable-structure rules
//! (`[task.vsga]`), each declared once with its default, range and doc.

use crate::plan::param::{declare_params, ABOVE_ZERO, MIN_EXEC_SPEED};
use crate::scenario::limits;

declare_params! {
    /// Parameters of the progressive GA (scenario `[task.ga]`).
    pub struct GaParams {
        population: usize = 50, from 1, to limits::POPULATION;
        /// Generations of a phase's search, which fix its evaluation budget:
        /// population × (generations + 1) individuals (the initial population and one per
        /// generation). Every variant gets that budget; an evaluation the VSGA spends on a
        /// random re-population (rule 3) is one generation fewer, so the GA ablations
        /// compare searches of equal cost.
        generations: usize = 30, from 1, to limits::GENERATIONS;
        /// m, steps per individual
        steps: usize = 10, from 1, to limits::GA_STEPS;
        /// ε (deg)
        step_deg: f64 = 2.0, from ABOVE_ZERO, to 90.0;
        pc: f64 = 0.8, from 0.0, to 1.0;
        pm: f64 = 0.05, from 0.0, to 1.0;
        /// C_max (m): fitness = C_max − d
        c_max: f64 = 1.0, from 0.0, to 1e6;
        /// Phases before the planner gives up.
        max_phases: usize = 40, from 1, to limits::PHASES;
        /// deg: a phase ends when every active joint is this close to the path's end
        follow_deg: f64 = 0.5, from ABOVE_ZERO, to 90.0;
        /// rad/s: peak joint speed while a phase's path is executed (a quintic time scaling
        /// over the whole phase, so the limb starts and stops without a jerk: a worm driven
        /// from rest at full speed kicks the body with its whole drive torque)
        exec_speed: f64 = 0.25, from MIN_EXEC_SPEED, to 10.0;
        /// deg: the smallest ε. Our refinement (the paper's ε → 0, m → ∞): each phase's ε is
        /// the step angle that covers twice the remaining distance in m steps at a 0.2 m
        /// lever, clamped to [min_step_deg, step_deg], so the path lattice gets finer near the
        /// target.
        min_step_deg: f64 = 0.1, from ABOVE_ZERO, to 90.0;
    }
    order {
        min_step_deg <= step_deg;
    }
}

declare_params! {
    /// Parameters of the variable-structure GA (SPEC §5.2, paper eqs. 5–9). The paper leaves
    /// Δ_i, k_c, k_cm, the oscillation test and the abort threshold undefined; ours are here,
    /// each rule switchable on its own (scenario `[task.vsga]`). With every rule off and
    /// `fitness_eq5` on, the VSGA is the plain progressive GA with eq. 5 for eq. 4; with
    /// `fitness_eq5` off it is the plain GA plus the rules.
    pub struct VsParams {
        /// Fitness by eq. 5 (C_max − Σ w_i f_i); off: eq. 4 (C_max − d, an aborted individual
        /// 0), as the plain GA.
        fitness_eq5: bool = true, from 0, to 1;
        /// Weights of eq. 5: w1 validity (f1 ∈ {0, 1}), w2 collision amount (f2, m), w3
        /// distance to the target (f3, m), w4 step length (f4, rad of joint travel).
        w_valid: f64 = 0.5, from 0.0, to 1e6;
        w_collision: f64 = 5.0, from 0.0, to 1e6;
        w_distance: f64 = 1.0, from 0.0, to 1e6;
        w_step: f64 = 0.002, from 0.0, to 1e6;
        /// m: f2 sums, over the path, how far the moving limb comes inside this clearance of
        /// a known obstacle.
        clearance: f64 = 0.03, from 0.0, to 1.0;
        /// Rule 1: abandon the elitist model in a generation where the search oscillates.
        abandon_elitism: bool = true, from 0, to 1;
        /// Oscillation test (a): the phase distance changes sign. Of the changes of the cup's
        /// distance to the target from one phase to the next over the last
        /// `oscillation_window` phases, those of at least `oscillation_mm` alternate in sign at
        /// least `oscillation_sign_changes` times (nearer, farther, nearer): every generation of
        /// the phase counts as oscillating.
        oscillation_sign: bool = true, from 0, to 1;
        /// Oscillation test (b), per generation: the elite alternates between configurations.
        /// The generation's elite would take the limb back (every active joint within
        /// `revisit_deg`) to where an earlier one of the last `oscillation_window` phases
        /// started, or to an earlier elite of this phase other than the last one.
        oscillation_revisit: bool = true, from 0, to 1;
        oscillation_window: usize = 4, from 1, to limits::PHASES;
        oscillation_sign_changes: usize = 2, from 1, to limits::PHASES;
        oscillation_mm: f64 = 1.0, from 0.0, to 1e6;
        revisit_deg: f64 = 0.5, from 0.0, to 180.0;
        /// Rule 2: expectation selection (eqs. 6–7) instead of fitness-proportionate.
        expectation_selection: bool = true, from 0, to 1;
        /// Rule 3: replace the population with a random one when at least `abort_fraction`
        /// of it is aborted (invalid); `repopulate_keep_elite` keeps the best individual in it
        /// (the paper: "replaced by a new population produced randomly", so off by default).
        repopulate: bool = true, from 0, to 1;
        abort_fraction: f64 = 0.9, from 0.0, to 1.0;
        repopulate_keep_elite: bool = false, from 0, to 1;
        /// Rule 4: adaptive Pc and Pm (eqs. 8–9, `plan::ga::adaptive_probability`):
        /// P = P0 (1 − r s(kΔ)) with r = (f − f_min)/(f_max − f_min), Δ = (f − f̄)/(f_max − f_min),
        /// s the logistic centred on 0; k_c for Pc, k_cm for Pm; each rate kept in its
        /// [min, max].
        adaptive: bool = true, from 0, to 1;
        k_c: f64 = 5.0, from 0.0, to 1e6;
        k_cm: f64 = 5.0, from 0.0, to 1e6;
        pc_min: f64 = 0.3, from 0.0, to 1.0;
        pc_max: f64 = 1.0, from 0.0, to 1.0;
        pm_min: f64 = 0.005, from 0.0, to 1.0;
        pm_max: f64 = 0.1, from 0.0, to 1.0;
    }
    order {
        pc_min <= pc_max;
        pm_min <= pm_max;
    }
}
