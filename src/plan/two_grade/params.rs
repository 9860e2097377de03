//! The two-grade planner's parameters (scenario `[task.two_grade]`), each with its
//! default; the README's "Method B" section says why each default is what it is.

use nalgebra::Vector3;

/// Parameters of the two-grade planner (scenario `[task.two_grade]`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TwoGradeParams {
    pub population: usize,
    /// Generations overall (Step 6: the elite after this generation is the objective).
    pub generations: usize,
    /// At most this many generations per inner run (Step 4).
    pub inner_generations: usize,
    /// Size of the NEW POPU array (Steps 4–5).
    pub new_popu: usize,
    /// Generations the final GA runs at least.
    pub final_generations: usize,
    /// First-grade searches (each with fresh random populations) before a move is given
    /// up when no objective yields a valid path.
    pub attempts: usize,
    pub pc: f64,
    pub pm: f64,
    /// Standard deviation of a mutation step, in gene units ([0, 1] spans a gene's range),
    /// and its scale in the final GA (finer steps near the optimum).
    pub mutation_sigma: f64,
    pub final_sigma_scale: f64,
    /// C_max of eq. 12.
    pub c_max: f64,
    /// Weights of eq. 12 (w1 validity, w2 collision amount per m, w3 distance per m) and
    /// ours (balance, per N·m of peel moment over the budget).
    pub w_valid: f64,
    pub w_collision: f64,
    pub w_distance: f64,
    pub w_balance: f64,
    /// m of f3 per rad of cup tilt from the wall normal.
    pub w_tilt: f64,
    /// Precision requirement (Step 4): cup within this of the objective point (m), tilted
    /// at most `precision_tilt_deg`, no collision amount, balanced.
    pub precision: f64,
    pub precision_tilt_deg: f64,
    /// N·m of balance excess (f4) the precision requirement allows.
    pub precision_balance: f64,
    /// deg: an objective whose cup would meet the wall more tilted than this is not used
    /// (the vacuum grips within the sidecar's attach tilt; the cup also droops on its
    /// sprung ankle).
    pub max_tilt_deg: f64,
    /// m, deg: the body's search range about its pose at the start of the move.
    pub body_range: f64,
    pub body_z_range: f64,
    pub body_angle_deg: f64,
    /// deg a stance ankle may bend (its joints stop at 30°).
    pub ankle_max_deg: f64,
    /// deg: with the cup on the target the knee must be bent at least this much; a leg
    /// near straight cannot press the cup on (seen in `climb_wall_two_cups`: a cup that met
    /// the wall 5.7° tilted with the knee 1.3° from straight and never gripped). 0 = off
    /// (the default: 10 made `climb_wall` seed 4 meet the wall tilted 5.1°).
    pub min_knee_deg: f64,
    /// m the body and the moving limb keep from surfaces and known obstacles (f2).
    pub clearance: f64,
    /// N·m of peel moment each of the two holding cups may carry while a limb is free.
    pub peel_budget: f64,
    /// × `peel_budget`: what a point of the checked path may carry (the objective's
    /// budget holds at the objective and the lift-off; between them the limb swings).
    pub path_peel_factor: f64,
    /// m/s².
    pub gravity: f64,
    /// m: the cup rises this far off the floor before it moves, and starts its approach
    /// this far out from the wall.
    pub lift: f64,
    pub approach: f64,
    /// m short of the wall plane the approach ends (the vacuum catches a cup within the
    /// sidecar's attach distance; pressing a stiff worm-driven limb into steel would load
    /// the holding cups).
    pub standoff: f64,
    /// rad/s: mean joint speed along the spline (the worms do 1 rad/s; fast limb motion
    /// peels the two holding cups).
    pub exec_speed: f64,
    /// m/s and rad/s: mean body speed and turn rate of a weight shift, which lasts at
    /// least `min_shift` s.
    pub body_speed: f64,
    pub body_turn_speed: f64,
    pub min_shift: f64,
    /// s: the spline is checked at this interval.
    pub check_dt: f64,
    /// s after arming before the cup creeps toward the surface at `creep_speed` (m/s), at
    /// most `max_press` (m) past the plane, until the vacuum catches it.
    pub creep_after: f64,
    pub creep_speed: f64,
    pub max_press: f64,
    /// s a cup may take to grip once armed; s the robot holds after a grip.
    pub attach_timeout: f64,
    pub settle: f64,
    /// s the robot holds after the release, while the ankle brakes engage.
    pub brake_wait: f64,
    /// Second grade: it switches on when the remaining path comes within
    /// `threat_clearance` (m) of a perceived obstacle; the path slows to a stop as the limb
    /// nears `stop_clearance`; it hands back once the limb is `resume_clearance` clear and
    /// the rest of the way is clear by `threat_clearance`.
    pub compliance: bool,
    pub threat_clearance: f64,
    pub stop_clearance: f64,
    pub resume_clearance: f64,
    /// s the second grade may stay on before the move fails.
    pub compliance_timeout: f64,
    /// m: the hand-back needs the phase-3 spline this clear of the obstacle.
    pub resume_path_clearance: f64,
    /// Knots of the phase-3 spline between the hand-back and the approach.
    pub resume_knots: usize,
    /// m the free cup keeps from the floor and the wall while the second grade bends the
    /// limb, and along the phase-3 spline until the bend has faded out.
    pub cup_clearance: f64,
    /// m a perceived obstacle moves before the path ahead is checked against it again
    /// (also one the swing was already taken past).
    pub recheck_distance: f64,
}

impl Default for TwoGradeParams {
    fn default() -> Self {
        TwoGradeParams {
            population: 50,
            generations: 100,
            inner_generations: 50,
            new_popu: 4,
            final_generations: 10,
            attempts: 3,
            pc: 0.8,
            pm: 0.15,
            mutation_sigma: 0.08,
            final_sigma_scale: 0.25,
            c_max: 10.0,
            w_valid: 5.0,
            w_collision: 50.0,
            w_distance: 20.0,
            w_balance: 2.0,
            w_tilt: 0.3,
            precision: 0.01,
            precision_tilt_deg: 2.0,
            precision_balance: 0.0,
            max_tilt_deg: 3.0,
            body_range: 0.09,
            body_z_range: 0.03,
            body_angle_deg: 8.0,
            ankle_max_deg: 25.0,
            min_knee_deg: 0.0,
            clearance: 0.02,
            peel_budget: 1.2,
            path_peel_factor: 1.25,
            gravity: 9.81,
            lift: 0.03,
            approach: 0.03,
            standoff: 0.002,
            exec_speed: 0.15,
            body_speed: 0.015,
            body_turn_speed: 0.1,
            min_shift: 1.0,
            check_dt: 0.05,
            creep_after: 0.4,
            creep_speed: 0.002,
            max_press: 0.001,
            attach_timeout: 3.0,
            settle: 0.5,
            brake_wait: 0.3,
            compliance: true,
            threat_clearance: 0.03,
            stop_clearance: 0.008,
            resume_clearance: 0.025,
            compliance_timeout: 20.0,
            resume_knots: 6,
            resume_path_clearance: 0.005,
            recheck_distance: 0.005,
            cup_clearance: 0.001,
        }
    }
}

/// One move of a climb: put `limb`'s cup on `target` (a point of a steel surface, world).
#[derive(Debug, Clone, PartialEq)]
pub struct ClimbMove {
    pub limb: usize,
    pub target: Vector3<f64>,
}
