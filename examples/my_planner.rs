//! A planner of one's own, with the whole trilimb command line: `straight_reach` takes a
//! scenario's `[task.reach]`, shifts the body over the other two cups, lets the cup go,
//! and moves the limb's joints straight to the leg-IK solution for the target, correcting
//! from the measured cup until it is within half the tolerance (the Guide's "Write a
//! planner"). Run it like `trilimb`:
//! `cargo run --release --example my_planner -- run worlds/reach_static.toml --planner straight_reach`.

use std::process::ExitCode;
use trilimb::kin;
use trilimb::plan::reach::{prep_steps, ReachTask};
use trilimb::plan::registry::Registry;
use trilimb::plan::step::{LimbPath, Polyline, Settle, Step, SwingPath};
use trilimb::plan::{Next, Planner, PlannerKind, Problem, Report, Solution, Status, Termination};

/// rad/s the joints move at (the profile's peak), s a move takes at least, the most
/// correction moves, the fixed-point iterations that put the face (not the ankle) on the
/// goal, and when a move has settled: its joints within rad of the end, or s after it.
const SPEED: f64 = 0.3;
const MIN_DURATION: f64 = 0.5;
const MAX_MOVES: usize = 4;
const IK_ITERATIONS: usize = 8;
const SETTLE: Settle = Settle {
    tolerance: 0.002,
    timeout: Some(1.0),
};

struct StraightReach {
    task: ReachTask,
    /// Moves handed out so far (0: the balance shift and release are next).
    moves: usize,
}

impl Planner for StraightReach {
    fn kind(&self) -> PlannerKind {
        PlannerKind::Registered("straight_reach")
    }

    fn solve(&mut self, _: &Problem, _: &Termination) -> Solution {
        Solution::new(Status::Exact, "a straight joint move per correction")
    }

    fn next(&mut self, p: &Problem, _: &Termination, _: &mut Report) -> Next {
        let (model, obs, limb) = (p.model, p.start, self.task.limb);
        self.moves += 1;
        if self.moves == 1 {
            return Next::Steps(prep_steps(&self.task));
        }
        let error = self.task.target - obs.cups[limb].face;
        if error.norm() <= self.task.tolerance / 2.0 {
            return Next::Done;
        }
        if self.moves > MAX_MOVES + 1 {
            return Next::Failed(format!(
                "{:.1} mm off after {MAX_MOVES} moves",
                error.norm() * 1e3
            ));
        }
        // The face where the commanded joints put it (the measured ankle angles: braked),
        // and the goal in those terms: the servos' sag under load is corrected move by move.
        let (worm, cup) = (model.limbs[limb].worm, model.limbs[limb].cup_link);
        let mut q: Vec<f64> = p.targets.to_vec();
        for &j in &model.limbs[limb].ankle {
            q[j] = obs.q[j];
        }
        let face = |q: &[f64]| kin::cup_face(model, &kin::forward(model, &p.plan_base, q), cup).0;
        let goal = self.task.target + (face(&q) - obs.cups[limb].face);
        // Leg IK of the ankle, moved until the face is on the goal (a fixed-point iteration).
        let from = worm.map(|j| p.targets[j]);
        let mut ankle = kin::forward(model, &p.plan_base, &q)[cup]
            .translation
            .vector;
        for _ in 0..IK_ITERATIONS {
            let local = p
                .plan_base
                .inverse_transform_point(&(ankle + goal - face(&q)).into());
            match kin::leg_ik(model, limb, &local.coords, &from) {
                Ok(to) => worm.iter().zip(to).for_each(|(&j, v)| q[j] = v),
                Err(e) => {
                    return Next::Failed(format!("the target is out of the leg's reach: {e}"))
                }
            }
            ankle = kin::forward(model, &p.plan_base, &q)[cup]
                .translation
                .vector;
        }
        let to = worm.map(|j| q[j]);
        Next::Steps(vec![Step::Swing {
            limb,
            path: SwingPath::Joints(LimbPath::Polyline(Polyline::at_peak_speed(
                vec![from, to],
                SPEED,
                MIN_DURATION,
            ))),
            settle: Some(SETTLE),
            approach: None,
        }])
    }
}

fn main() -> ExitCode {
    let mut planners = Registry::new();
    planners
        .register(
            "straight_reach",
            "straight joint moves to the reach target",
            |cx| {
                let task = cx.reach()?.ok_or("straight_reach needs a [task.reach]")?;
                Ok(Box::new(StraightReach { task, moves: 0 }))
            },
        )
        .expect("a new planner name");
    trilimb::cli::main_with(planners)
}
