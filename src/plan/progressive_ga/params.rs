//! The parameters of Method A: the GA (`[task.ga]`) and the variable-structure rules
//! (`[task.vsga]`), each with its default.

/// Parameters of the progressive GA (scenario `[task.ga]`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GaParams {
    pub population: usize,
    pub generations: usize,
    /// m, steps per individual
    pub steps: usize,
    /// ε (deg)
    pub step_deg: f64,
    pub pc: f64,
    pub pm: f64,
    /// C_max (m): fitness = C_max − d
    pub c_max: f64,
    /// Phases before the planner gives up.
    pub max_phases: usize,
    /// deg: a phase ends when every active joint is this close to the path's end
    pub follow_deg: f64,
    /// rad/s: peak joint speed while a phase's path is executed (a quintic time scaling
    /// over the whole phase, so the limb starts and stops without a jerk: a worm driven
    /// from rest at full speed kicks the body with its whole drive torque)
    pub exec_speed: f64,
    /// deg: the smallest ε. Our refinement (the paper's ε → 0, m → ∞): each phase's ε is
    /// the step angle that covers twice the remaining distance in m steps at a 0.2 m
    /// lever, clamped to [min_step_deg, step_deg], so the path lattice gets finer near the
    /// target.
    pub min_step_deg: f64,
}

impl Default for GaParams {
    fn default() -> Self {
        GaParams {
            population: 50,
            generations: 30,
            steps: 10,
            step_deg: 2.0,
            pc: 0.8,
            pm: 0.05,
            c_max: 1.0,
            max_phases: 40,
            follow_deg: 0.5,
            exec_speed: 0.25,
            min_step_deg: 0.1,
        }
    }
}

/// Parameters of the variable-structure GA (SPEC §5.2, paper eqs. 5–9). The paper leaves
/// Δ_i, k_c, k_cm, the oscillation test and the abort threshold undefined; ours are here,
/// each rule switchable on its own (scenario `[task.vsga]`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VsParams {
    /// Weights of eq. 5: w1 validity (f1 ∈ {0, 1}), w2 collision amount (f2, m), w3
    /// distance to the target (f3, m), w4 step length (f4, rad of joint travel).
    pub w_valid: f64,
    pub w_collision: f64,
    pub w_distance: f64,
    pub w_step: f64,
    /// m: f2 sums, over the path, how far the moving limb comes inside this clearance of
    /// a known obstacle.
    pub clearance: f64,
    /// Rule 1: abandon the elitist model for a phase when the search oscillates.
    pub abandon_elitism: bool,
    /// The oscillation test: the cup got less than `oscillation_mm` nearer the target
    /// over the last `oscillation_phases` phases.
    pub oscillation_phases: usize,
    pub oscillation_mm: f64,
    /// Rule 2: expectation selection (eqs. 6–7) instead of fitness-proportionate.
    pub expectation_selection: bool,
    /// Rule 3: replace the population with a random one when at least `abort_fraction`
    /// of it is invalid.
    pub repopulate: bool,
    pub abort_fraction: f64,
    /// Rule 4: adaptive Pc and Pm (eqs. 8–9) with constants k_c and k_cm; Δ_i = (f_i − f̄) /
    /// (f_max − f_min).
    pub adaptive: bool,
    pub k_c: f64,
    pub k_cm: f64,
    pub pc_min: f64,
    pub pm_min: f64,
}

impl Default for VsParams {
    fn default() -> Self {
        VsParams {
            w_valid: 0.5,
            w_collision: 5.0,
            w_distance: 1.0,
            w_step: 0.002,
            clearance: 0.03,
            abandon_elitism: true,
            oscillation_phases: 3,
            oscillation_mm: 2.0,
            expectation_selection: true,
            repopulate: true,
            abort_fraction: 0.9,
            adaptive: true,
            k_c: 5.0,
            k_cm: 5.0,
            pc_min: 0.3,
            pm_min: 0.005,
        }
    }
}
