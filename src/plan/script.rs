//! Scripted tasks: the steps of a scenario's `[[task.step]]` list, executed in order.
//! Stance legs always get their targets from stance IK of the planned body pose
//! (SPEC section 2: never joint-space interpolation of a closed chain); a swinging leg
//! gets its targets from leg IK of its planned cup path.

use super::{
    Command, CupCommand, Observation, Param, Planner, Problem, Solution, Status, Termination,
};
use crate::kin;
use crate::model::RobotModel;
use crate::scenario::Step;
use nalgebra::{Isometry3, Point3, Translation3, Vector3};

/// How far a cup is pressed past the surface while attaching (m).
pub const PRESS_DEPTH: f64 = 0.0;

/// A swing in progress: the path of the moving cup's ankle centre.
#[derive(Debug, Clone)]
struct Swing {
    limb: usize,
    /// Ankle centre at the start and at the end, touching the surface (world, m).
    start: Vector3<f64>,
    goal: Vector3<f64>,
    normal: Vector3<f64>,
    lift: f64,
}

impl Swing {
    /// Ankle position at phase `u` ∈ [0, 1]: lift (first quarter), carry (middle half),
    /// lower (last quarter), each with a smooth velocity profile.
    fn ankle_at(&self, u: f64) -> Vector3<f64> {
        let up = self.normal * self.lift;
        if u < 0.25 {
            self.start + up * smooth(u / 0.25)
        } else if u < 0.75 {
            self.start + up + (self.goal - self.start) * smooth((u - 0.25) / 0.5)
        } else {
            self.goal + up * (1.0 - smooth((u - 0.75) / 0.25))
        }
    }
}

/// Quintic smoothstep: zero velocity and acceleration at both ends.
pub fn smooth(u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    u * u * u * (10.0 + u * (-15.0 + 6.0 * u))
}

/// The scripted-task planner.
pub struct ScriptPlanner {
    steps: Vec<Step>,
    index: usize,
    started: Option<f64>,
    /// The planned body pose (world) as of the last tick.
    base_plan: Option<Isometry3<f64>>,
    /// Start and end of the body motion in progress.
    shift: Option<(Isometry3<f64>, Isometry3<f64>)>,
    swing: Option<Swing>,
    /// Where each free cup's ankle centre is held (world), once it has been released.
    free_ankle: Vec<Option<Vector3<f64>>>,
    targets: Vec<f64>,
    /// The normal of the surface each cup last held on.
    released_normal: Vec<Option<Vector3<f64>>>,
    failed: Option<String>,
}

impl ScriptPlanner {
    pub fn new(steps: Vec<Step>) -> Self {
        ScriptPlanner {
            steps,
            index: 0,
            started: None,
            base_plan: None,
            shift: None,
            swing: None,
            free_ankle: Vec::new(),
            targets: Vec::new(),
            released_normal: Vec::new(),
            failed: None,
        }
    }

    fn limb(model: &RobotModel, name: &str) -> usize {
        model.limb_id(name).unwrap_or(0)
    }
}

impl Planner for ScriptPlanner {
    fn name(&self) -> &str {
        "script"
    }

    fn params(&self) -> Vec<Param> {
        vec![Param {
            name: "press_depth",
            value: PRESS_DEPTH,
            min: 0.0,
            max: 0.005,
            doc: "m a cup is pressed past the surface while attaching (fixed)",
        }]
    }

    /// Checks the script kinematically before it runs: the body pose after every step and
    /// every swing's path (start, lifted, carried, set down) must be reachable by leg IK,
    /// and every holding leg by stance IK. A script that cannot be executed is
    /// `Infeasible`, naming the step and the leg.
    fn solve(&mut self, problem: &Problem, termination: &Termination) -> Solution {
        let (model, obs) = (problem.model, problem.start);
        let mut base = obs.base;
        let mut q = obs.q.to_vec();
        let mut holding: Vec<bool> = obs.cups.iter().map(|c| c.holding()).collect();
        let mut ankle: Vec<Vector3<f64>> = obs
            .cups
            .iter()
            .map(|c| c.anchor_ankle.unwrap_or(c.ankle))
            .collect();
        let mut cups = obs.cups.to_vec();
        // From the step in progress on: a re-plan checks what is left to do.
        for (i, step) in self.steps.iter().enumerate().skip(self.index) {
            if termination.should_stop() {
                return Solution {
                    status: Status::Timeout,
                    detail: format!("stopped before checking step {i}"),
                };
            }
            let mut views = obs.clone();
            views.cups = &cups;
            match step {
                Step::ShiftBody {
                    by, unload, margin, ..
                } => {
                    base = if let Some(b) = by {
                        Isometry3::from_parts(
                            Translation3::from(base.translation.vector + Vector3::from(*b)),
                            base.rotation,
                        )
                    } else if let Some(u) = unload {
                        balance_pose(model, &views, &base, Self::limb(model, u), *margin, &q)
                    } else {
                        centroid_pose(&views, &base)
                    };
                }
                Step::Release { limb } => holding[Self::limb(model, limb)] = false,
                Step::Swing { limb, by, lift, .. } => {
                    let l = Self::limb(model, limb);
                    let n = obs.up;
                    let start = ankle[l];
                    let goal = start + Vector3::from(*by);
                    for (what, p) in [
                        ("lifted", start + n * *lift),
                        ("carried", goal + n * *lift),
                        ("set down", goal),
                    ] {
                        let local = base.inverse_transform_point(&Point3::from(p)).coords;
                        let reference = [
                            q[model.limbs[l].worm[0]],
                            q[model.limbs[l].worm[1]],
                            q[model.limbs[l].worm[2]],
                        ];
                        match kin::leg_ik(model, l, &local, &reference) {
                            Ok(s) => {
                                for (&j, v) in model.limbs[l].worm.iter().zip(s) {
                                    q[j] = v;
                                }
                            }
                            Err(e) => return Solution { status: Status::Infeasible, detail: format!("step {i} ({}): leg {limb} cannot reach the {what} point: {e:?}", step_label(step)) },
                        }
                    }
                    ankle[l] = goal;
                }
                Step::Attach { limb, .. } => {
                    let l = Self::limb(model, limb);
                    holding[l] = true;
                    cups[l].state = "attached";
                    cups[l].anchor_ankle = Some(ankle[l]);
                    cups[l].anchor = Some(ankle[l] - obs.up * model.cup_geom.face_offset);
                    cups[l].normal = Some(obs.up);
                }
                Step::Hold { .. } => {}
            }
            for (l, h) in holding.iter().enumerate() {
                if !*h {
                    if matches!(step, Step::Release { .. }) {
                        cups[l].state = "free";
                    }
                    continue;
                }
                let reference = [
                    q[model.limbs[l].worm[0]],
                    q[model.limbs[l].worm[1]],
                    q[model.limbs[l].worm[2]],
                ];
                match kin::stance_ik(model, l, &base, &ankle[l], &reference) {
                    Ok(s) => {
                        for (&j, v) in model.limbs[l].worm.iter().zip(s) {
                            q[j] = v;
                        }
                    }
                    Err(e) => {
                        return Solution {
                            status: Status::Infeasible,
                            detail: format!(
                                "step {i} ({}): stance leg {} cannot hold the body pose: {e:?}",
                                step_label(step),
                                model.limbs[l].name
                            ),
                        }
                    }
                }
            }
        }
        Solution {
            status: Status::Exact,
            detail: format!(
                "{} steps left, every pose reachable",
                self.steps.len() - self.index.min(self.steps.len())
            ),
        }
    }

    fn tick(&mut self, model: &RobotModel, obs: &Observation) -> Command {
        let mut cmd = Command::default();
        if self.targets.is_empty() {
            self.targets = obs.q.to_vec();
            self.free_ankle = vec![None; model.limbs.len()];
            self.released_normal = vec![None; model.limbs.len()];
            self.base_plan = Some(obs.base);
        }
        let mut base_now = self.base_plan.unwrap_or(obs.base);
        let mut planned_base = base_now;
        if let Some(reason) = &self.failed {
            cmd.failed = Some(reason.clone());
        }
        // Advance through the steps.
        while self.failed.is_none() && self.index < self.steps.len() {
            let step = self.steps[self.index].clone();
            let t0 = *self.started.get_or_insert_with(|| {
                cmd.phase = Some(step_label(&step));
                obs.time
            });
            let elapsed = obs.time - t0;
            let finished = match &step {
                Step::Hold { duration } => elapsed >= *duration - 1e-9,
                Step::ShiftBody {
                    duration,
                    by,
                    unload,
                    center,
                    margin,
                } => {
                    if self.shift.is_none() {
                        let from = base_now;
                        let to = if let Some(b) = by {
                            Isometry3::from_parts(
                                Translation3::from(from.translation.vector + Vector3::from(*b)),
                                from.rotation,
                            )
                        } else if let Some(u) = unload {
                            balance_pose(
                                model,
                                obs,
                                &from,
                                Self::limb(model, u),
                                *margin,
                                &self.targets,
                            )
                        } else {
                            let _ = center;
                            centroid_pose(obs, &from)
                        };
                        self.shift = Some((from, to));
                    }
                    let (from, to) = self.shift.unwrap_or((base_now, base_now));
                    let s = smooth(elapsed / duration);
                    planned_base = Isometry3::from_parts(
                        Translation3::from(from.translation.vector.lerp(&to.translation.vector, s)),
                        from.rotation.slerp(&to.rotation, s),
                    );
                    if elapsed >= *duration - 1e-9 {
                        self.shift = None;
                        planned_base = to;
                        true
                    } else {
                        false
                    }
                }
                Step::Release { limb } => {
                    let l = Self::limb(model, limb);
                    cmd.cups.push(CupCommand::Release(l));
                    // Hold the ankle where it is: the cup stays put on the surface.
                    self.free_ankle[l] = Some(obs.cups[l].ankle);
                    self.released_normal[l] = obs.cups[l].normal;
                    true
                }
                Step::Swing {
                    limb,
                    by,
                    lift,
                    duration,
                } => {
                    let l = Self::limb(model, limb);
                    if self.swing.is_none() {
                        let start = self.free_ankle[l].unwrap_or(obs.cups[l].ankle);
                        // The surface it stood on; a swing starts from a released cup.
                        let normal = self.released_normal[l].unwrap_or(obs.up);
                        self.swing = Some(Swing {
                            limb: l,
                            start,
                            goal: start + Vector3::from(*by),
                            normal,
                            lift: *lift,
                        });
                    }
                    let sw = self.swing.clone().expect("set above");
                    let u = elapsed / duration;
                    self.free_ankle[sw.limb] = Some(sw.ankle_at(u));
                    u >= 1.0
                }
                Step::Attach { limb, timeout } => {
                    let l = Self::limb(model, limb);
                    if elapsed == 0.0 {
                        cmd.cups.push(CupCommand::Arm(l));
                    }
                    // Press the cup a little past the surface while the vacuum builds.
                    let normal = self.swing.as_ref().map(|s| s.normal).unwrap_or(obs.up);
                    let goal = self
                        .swing
                        .as_ref()
                        .map(|s| s.goal)
                        .unwrap_or(obs.cups[l].ankle);
                    let press = smooth(elapsed / 0.2) * PRESS_DEPTH;
                    if !obs.cups[l].holding() {
                        self.free_ankle[l] = Some(goal - normal * press);
                    }
                    if obs.cups[l].holding() {
                        self.free_ankle[l] = None;
                        self.swing = None;
                        true
                    } else if elapsed > *timeout {
                        self.failed = Some(format!("cup {limb} did not attach within {timeout} s"));
                        cmd.failed = self.failed.clone();
                        false
                    } else {
                        false
                    }
                }
            };
            if finished {
                base_now = planned_base;
                self.index += 1;
                self.started = None;
                if self.index < self.steps.len() {
                    // The next step starts on this same tick.
                    continue;
                }
            }
            break;
        }
        cmd.done = self.index >= self.steps.len();

        // Joint targets: stance IK for holding cups, leg IK along the path for free ones.
        for (li, limb) in model.limbs.iter().enumerate() {
            let cup = &obs.cups[li];
            let reference = [
                self.targets[limb.worm[0]],
                self.targets[limb.worm[1]],
                self.targets[limb.worm[2]],
            ];
            let solved = if let (true, Some(anchor)) = (cup.holding(), cup.anchor_ankle) {
                kin::stance_ik(model, li, &planned_base, &anchor, &reference)
            } else if let Some(ankle) = self.free_ankle[li] {
                let local = planned_base
                    .inverse_transform_point(&Point3::from(ankle))
                    .coords;
                kin::leg_ik(model, li, &local, &reference)
            } else {
                Ok(reference)
            };
            match solved {
                Ok(q) => {
                    for (&j, v) in limb.worm.iter().zip(q) {
                        self.targets[j] = v;
                    }
                }
                Err(e) => {
                    if self.failed.is_none() {
                        self.failed = Some(format!(
                            "leg {} cannot follow the plan at t = {:.3} s: {e:?}",
                            limb.name, obs.time
                        ));
                        cmd.failed = self.failed.clone();
                    }
                }
            }
        }
        self.base_plan = Some(planned_base);
        cmd.worm_targets = self.targets.clone();
        cmd.planned_base = Some(planned_base);
        cmd
    }
}

fn step_label(s: &Step) -> String {
    match s {
        Step::Hold { duration } => format!("hold {duration} s"),
        Step::ShiftBody { by: Some(b), .. } => format!("shift body by {b:?} m"),
        Step::ShiftBody {
            unload: Some(l), ..
        } => format!("shift body over the cups other than {l} (balance)"),
        Step::ShiftBody { .. } => "shift body to the centroid of the cups".into(),
        Step::Release { limb } => format!("release cup {limb}"),
        Step::Swing { limb, by, .. } => format!("swing cup {limb} by {by:?} m"),
        Step::Attach { limb, .. } => format!("attach cup {limb}"),
    }
}

/// The body pose (same height and orientation) that puts the centre of mass `margin` m
/// from the line through the holding cups other than `unload`'s, on the unloaded cup's
/// side (0: on the line). Our addition to the paper (SPEC section 2, balance): found by a few
/// fixed-point iterations of stance IK + forward kinematics.
fn balance_pose(
    model: &RobotModel,
    obs: &Observation,
    from: &Isometry3<f64>,
    unload: usize,
    margin: f64,
    targets: &[f64],
) -> Isometry3<f64> {
    let others: Vec<usize> = (0..model.limbs.len())
        .filter(|&l| l != unload && obs.cups[l].holding())
        .collect();
    if others.len() != 2 {
        return *from;
    }
    let up = obs.up;
    let flat = |v: Vector3<f64>| v - up * v.dot(&up);
    let p1 = flat(
        obs.cups[others[0]]
            .anchor
            .unwrap_or(obs.cups[others[0]].face),
    );
    let p2 = flat(
        obs.cups[others[1]]
            .anchor
            .unwrap_or(obs.cups[others[1]].face),
    );
    let line = (p2 - p1).normalize();
    let away = {
        let u = flat(obs.cups[unload].face) - p1;
        -(u - line * u.dot(&line)).normalize()
    };
    let mut pose = *from;
    let mut q = targets.to_vec();
    for _ in 0..8 {
        for (li, limb) in model.limbs.iter().enumerate() {
            let c = &obs.cups[li];
            if let (Some(a), true) = (c.anchor_ankle, c.holding()) {
                let r = [q[limb.worm[0]], q[limb.worm[1]], q[limb.worm[2]]];
                if let Ok(s) = kin::stance_ik(model, li, &pose, &a, &r) {
                    for (&j, v) in limb.worm.iter().zip(s) {
                        q[j] = v;
                    }
                }
            }
        }
        let com = flat(kin::center_of_mass(model, &kin::forward(model, &pose, &q)));
        let rel = com - p1;
        let off = rel - line * rel.dot(&line);
        let err = off + away * margin;
        pose.translation.vector -= err;
        if err.norm() < 1e-5 {
            break;
        }
    }
    pose
}

/// The body pose over the centroid of the holding cups, same height and orientation.
fn centroid_pose(obs: &Observation, from: &Isometry3<f64>) -> Isometry3<f64> {
    let held: Vec<Vector3<f64>> = obs
        .cups
        .iter()
        .filter(|c| c.holding())
        .filter_map(|c| c.anchor)
        .collect();
    if held.is_empty() {
        return *from;
    }
    let c = held.iter().sum::<Vector3<f64>>() / held.len() as f64;
    let up = obs.up;
    let mut t = from.translation.vector;
    let d = c - t;
    t += d - up * d.dot(&up);
    Isometry3::from_parts(Translation3::from(t), from.rotation)
}
