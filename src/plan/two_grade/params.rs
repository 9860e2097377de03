//! The two-grade planner's parameters (scenario `[task.two_grade]`), each with its
//! default; the README's "Method B" section says why each default is what it is.

use crate::plan::param::{declare_params, ABOVE_ZERO, MIN_CHECK_DT, MIN_EXEC_SPEED};
use crate::scenario::limits;
use nalgebra::Vector3;
declare_params! {
    /// Parameters of the two-grade planner (scenario `[task.two_grade]`).
    pub struct TwoGradeParams {
        population: usize = 50, from 1, to limits::POPULATION;
        /// Steps 1–6 as the paper states them (on) or the round-one budget (off, the
        /// default). On: exactly `new_popu` inner runs, each at most `inner_generations`
        /// and stopping at a precise elite, fill NEW POPU; the final GA then runs its own
        /// `final_generations` (at most `new_popu` × `inner_generations` +
        /// `final_generations` in all; README, Method B, for 20 and 50). Off: the inner
        /// runs share `generations` − `final_generations`, so NEW POPU may hold fewer than
        /// `new_popu`, and the final GA runs on to generation `generations`. Off by default
        /// because with it on, `climb_wall_two_cups` seed 3 tears cup a off the wall in the
        /// second move's weight shift (160 N pull-off, README).
        fill_new_popu: bool = false, from 0, to 1;
        /// Generations overall with `fill_new_popu` off (Step 6).
        generations: usize = 100, from 1, to limits::GENERATIONS;
        /// At most this many generations per inner run (Step 4: "at most 50").
        inner_generations: usize = 50, from 1, to limits::GENERATIONS;
        /// Size of the NEW POPU array (Steps 4–5).
        new_popu: usize = 4, from 1, to limits::POPULATION;
        /// Generations of the final GA: at least this many with `fill_new_popu` off, exactly
        /// this many with it on.
        final_generations: usize = 10, from 0, to limits::GENERATIONS;
        /// First-grade searches (each with fresh random populations) before a move is given
        /// up when no objective yields a valid path.
        attempts: usize = 3, from 1, to limits::ATTEMPTS;
        pc: f64 = 0.8, from 0.0, to 1.0;
        pm: f64 = 0.15, from 0.0, to 1.0;
        /// Standard deviation of a mutation step, in gene units ([0, 1] spans a gene's range),
        /// and its scale in the final GA (finer steps near the optimum).
        mutation_sigma: f64 = 0.08, from 0.0, to 1e3;
        final_sigma_scale: f64 = 0.25, from 0.0, to 1e3;
        /// C_max of eq. 12.
        c_max: f64 = 10.0, from 0.0, to 1e6;
        /// Weights of eq. 12 (w1 validity, w2 collision amount per m, w3 distance per m) and
        /// ours (balance, per N·m of peel moment over the budget).
        w_valid: f64 = 5.0, from 0.0, to 1e6;
        w_collision: f64 = 50.0, from 0.0, to 1e6;
        w_distance: f64 = 20.0, from 0.0, to 1e6;
        w_balance: f64 = 2.0, from 0.0, to 1e6;
        /// m of f3 per rad of cup tilt from the wall normal.
        w_tilt: f64 = 0.3, from 0.0, to 1e6;
        /// Precision requirement (Step 4): cup within this of the objective point (m), tilted
        /// at most `precision_tilt_deg`, no collision amount, balanced.
        precision: f64 = 0.01, from ABOVE_ZERO, to 100.0;
        precision_tilt_deg: f64 = 2.0, from 0.0, to 180.0;
        /// N·m of balance excess (f4) the precision requirement allows.
        precision_balance: f64 = 0.0, from 0.0, to 1e3;
        /// deg: an objective whose cup would meet the wall more tilted than this is not used
        /// (the vacuum grips within the sidecar's attach tilt; the cup also droops on its
        /// sprung ankle).
        max_tilt_deg: f64 = 3.0, from 0.0, to 180.0;
        /// m, deg: the body's search range about its pose at the start of the move.
        body_range: f64 = 0.09, from 0.0, to 10.0;
        body_z_range: f64 = 0.03, from 0.0, to 10.0;
        body_angle_deg: f64 = 8.0, from 0.0, to 180.0;
        /// deg a stance ankle may bend (its joints stop at 30°).
        ankle_max_deg: f64 = 25.0, from 0.0, to 180.0;
        /// deg: with the cup on the target the knee must be bent at least this much; a leg
        /// near straight cannot press the cup on (seen in `climb_wall_two_cups`: a cup that met
        /// the wall 5.7° tilted with the knee 1.3° from straight and never gripped). 0 = off
        /// (the default: 10 made `climb_wall` seed 4 meet the wall tilted 5.1°).
        min_knee_deg: f64 = 0.0, from 0.0, to 180.0;
        /// m the body and the moving limb keep from surfaces and known obstacles (f2).
        clearance: f64 = 0.02, from 0.0, to 10.0;
        /// N·m of peel moment each of the two holding cups may carry while a limb is free.
        peel_budget: f64 = 1.2, from ABOVE_ZERO, to 1e3;
        /// × `peel_budget`: what a point of the checked path may carry (the objective's
        /// budget holds at the objective and the lift-off; between them the limb swings).
        path_peel_factor: f64 = 1.25, from 0.0, to 1e3;
        /// m/s².
        gravity: f64 = 9.81, from ABOVE_ZERO, to 1000.0;
        /// m: the cup rises this far off the floor before it moves, and starts its approach
        /// this far out from the wall.
        lift: f64 = 0.03, from 0.0, to 10.0;
        approach: f64 = 0.03, from 0.0, to 10.0;
        /// m short of the wall plane the approach ends (the vacuum catches a cup within the
        /// sidecar's attach distance; pressing a stiff worm-driven limb into steel would load
        /// the holding cups).
        standoff: f64 = 0.002, from 0.0, to 10.0;
        /// rad/s: mean joint speed along the spline (the worms do 1 rad/s; fast limb motion
        /// peels the two holding cups).
        exec_speed: f64 = 0.15, from MIN_EXEC_SPEED, to 10.0;
        /// m/s and rad/s: mean body speed and turn rate of a weight shift, which lasts at
        /// least `min_shift` s.
        body_speed: f64 = 0.015, from ABOVE_ZERO, to 10.0;
        body_turn_speed: f64 = 0.1, from ABOVE_ZERO, to 10.0;
        min_shift: f64 = 1.0, from 0.0, to 3600.0;
        /// s: the spline is checked at this interval.
        check_dt: f64 = 0.05, from MIN_CHECK_DT, to 60.0;
        /// s after arming before the cup creeps toward the surface at `creep_speed` (m/s), at
        /// most `max_press` (m) past the plane, until the vacuum catches it.
        creep_after: f64 = 0.4, from 0.0, to 3600.0;
        creep_speed: f64 = 0.002, from 0.0, to 10.0;
        max_press: f64 = 0.001, from 0.0, to 1.0;
        /// s a cup may take to grip once armed; s the robot holds after a grip.
        attach_timeout: f64 = 3.0, from ABOVE_ZERO, to 3600.0;
        settle: f64 = 0.5, from 0.0, to 3600.0;
        /// s the robot holds after the release, while the ankle brakes engage.
        brake_wait: f64 = 0.3, from 0.0, to 3600.0;
        /// Second grade: it switches on when the remaining path comes within
        /// `threat_clearance` (m) of a perceived obstacle; the path slows to a stop as the limb
        /// nears `stop_clearance`; it hands back once the limb is `resume_clearance` clear and
        /// the rest of the way is clear by `threat_clearance`.
        compliance: bool = true, from 0, to 1;
        threat_clearance: f64 = 0.03, from 0.0, to 10.0;
        stop_clearance: f64 = 0.008, from 0.0, to 10.0;
        resume_clearance: f64 = 0.025, from 0.0, to 10.0;
        /// s the second grade may stay on before the move fails.
        compliance_timeout: f64 = 20.0, from ABOVE_ZERO, to 3600.0;
        /// m: the hand-back needs the phase-3 spline this clear of the obstacle.
        resume_path_clearance: f64 = 0.005, from 0.0, to 10.0;
        /// Knots of the phase-3 spline between the hand-back and the approach.
        resume_knots: usize = 6, from 1, to 1000;
        /// m the free cup keeps from the floor and the wall while the second grade bends the
        /// limb, and along the phase-3 spline until the bend has faded out.
        cup_clearance: f64 = 0.001, from 0.0, to 10.0;
        /// Phase 3 re-plans the goal (the cup returns to where it stood and the first
        /// grade runs again with the obstacle known) at most `max_replans` times per move
        /// (0: never): at once when no approach knot is clear of the obstacle, and, with
        /// `replan_when_stuck`, also after `replan_after` s of the second grade without a
        /// clear hand-back. While the re-planned move has no valid path the robot waits
        /// `replan_after` s and tries again. The timeout trigger is off by default: on the
        /// main job the ball stays, the re-plan after 3 s finds no path 30 mm clear of it
        /// and the move waits out its time, where the bend passes (README, "Unseen
        /// scenarios", goal re-plan).
        replan_after: f64 = 3.0, from 0.0, to 3600.0;
        max_replans: usize = 1, from 0, to 100;
        replan_when_stuck: bool = false, from 0, to 1;
        /// m a perceived obstacle moves before the path ahead is checked against it again
        /// (also one the swing was already taken past).
        recheck_distance: f64 = 0.005, from 0.0, to 100.0;
        /// Second grade (ours, not the paper's): the spline's clock slows with the limb's
        /// clearance to a stop at `stop_clearance`. Off, it runs at the planned rate except
        /// where it waits at the approach knot or for the free cup's surface gap.
        clock_slowdown: bool = true, from 0, to 1;
    }
    order {
        stop_clearance <= threat_clearance;
        stop_clearance <= resume_clearance;
    }
}

/// One move of a climb: put `limb`'s cup on `target` (a point of a steel surface, world).
#[derive(Debug, Clone, PartialEq)]
pub struct ClimbMove {
    pub limb: usize,
    pub target: Vector3<f64>,
}
