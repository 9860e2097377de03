//! The planner's steps as the executor carries them out, checked first: every number
//! finite and in range, every limb the model's, every joint waypoint three angles within
//! the joint limits. A step that fails a check is the planner's fault (`planner_failed`),
//! named by its index and field.

use super::protocol::{Pose, SettleMsg, StepMsg};
use crate::model::RobotModel;
use crate::plan::step::{AnkleSwing, Blend, BodyGoal, LimbPath, Polyline, Settle, Step, SwingPath};
use crate::scenario::limits;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};

/// The fastest a swing's clock may run (× real time) in a planner's `follow`.
pub const MAX_RATE: f64 = 10.0;

/// Most waypoints of one joint swing.
pub const MAX_WAYPOINTS: usize = 10_000;

/// What the checks need to know.
pub struct Bounds<'a> {
    pub model: &'a RobotModel,
    /// s: the longest step (the run's duration).
    pub duration: f64,
    /// The joints commanded when the steps were asked for (rad, model order): where a
    /// joint swing starts.
    pub targets: &'a [f64],
}

type Checked<T> = Result<T, String>;

fn finite(key: &str, v: f64) -> Checked<f64> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(format!("{key}: {v} is not a finite number"))
    }
}

fn within(key: &str, v: f64, lo: f64, hi: f64) -> Checked<f64> {
    finite(key, v)?;
    if v < lo || v > hi {
        return Err(format!("{key}: {v} is outside [{lo}, {hi}]"));
    }
    Ok(v)
}

fn vector(key: &str, v: [f64; 3], size: f64) -> Checked<Vector3<f64>> {
    for (i, x) in v.iter().enumerate() {
        within(&format!("{key}[{i}]"), *x, -size, size)?;
    }
    Ok(Vector3::from(v))
}

impl Bounds<'_> {
    fn limb(&self, key: &str, name: &str) -> Checked<usize> {
        self.model.limb_id(name).ok_or_else(|| {
            let names: Vec<&str> = self.model.limbs.iter().map(|l| l.name.as_str()).collect();
            format!(
                "{key}: the model has no limb '{name}' (it has {})",
                names.join(", ")
            )
        })
    }

    fn time(&self, key: &str, v: f64) -> Checked<f64> {
        finite(key, v)?;
        if v <= 0.0 || v > self.duration {
            return Err(format!(
                "{key}: {v} s is outside (0, {}] s (the run's duration)",
                self.duration
            ));
        }
        Ok(v)
    }

    fn pose(&self, key: &str, p: &Pose) -> Checked<Isometry3<f64>> {
        let t = vector(&format!("{key}.xyz"), p.xyz, limits::DISTANCE)?;
        for (i, x) in p.wxyz.iter().enumerate() {
            finite(&format!("{key}.wxyz[{i}]"), *x)?;
        }
        let [w, x, y, z] = p.wxyz;
        let q = Quaternion::new(w, x, y, z);
        if q.norm() < 1e-9 {
            return Err(format!("{key}.wxyz: a zero quaternion is no orientation"));
        }
        Ok(Isometry3::from_parts(
            Translation3::from(t),
            UnitQuaternion::from_quaternion(q),
        ))
    }

    /// Every step, in order. Err: the first step that fails a check, named `steps[i]`.
    pub fn steps(&self, steps: &[StepMsg]) -> Checked<Vec<Step>> {
        if steps.len() > limits::LIST {
            return Err(format!(
                "steps: {} steps in one answer, at most {}",
                steps.len(),
                limits::LIST
            ));
        }
        steps
            .iter()
            .enumerate()
            .map(|(i, s)| self.step(&format!("steps[{i}]"), s))
            .collect()
    }

    fn step(&self, k: &str, s: &StepMsg) -> Checked<Step> {
        Ok(match s {
            StepMsg::Wait { duration } => Step::Wait {
                duration: self.time(&format!("{k}.duration"), *duration)?,
            },
            StepMsg::Shift {
                duration,
                by,
                unload,
                margin,
                centroid,
                pose,
                blend,
            } => Step::Shift {
                goal: self.body_goal(k, *by, unload, *margin, *centroid, pose)?,
                duration: self.time(&format!("{k}.duration"), *duration)?,
                blend: match blend.as_deref() {
                    None | Some("quintic") => Blend::Quintic,
                    Some("cubic") => Blend::Cubic,
                    Some(b) => {
                        return Err(format!(
                            "{k}.blend: '{b}' is not a blend (quintic or cubic)"
                        ))
                    }
                },
            },
            StepMsg::Release { limb } => Step::Release {
                limb: self.limb(&format!("{k}.limb"), limb)?,
            },
            StepMsg::Swing {
                limb,
                duration,
                joints,
                ankle_by,
                lift,
                settle,
            } => {
                let l = self.limb(&format!("{k}.limb"), limb)?;
                let duration = self.time(&format!("{k}.duration"), *duration)?;
                let path = match (joints, ankle_by) {
                    (Some(points), None) => {
                        if lift.is_some() {
                            return Err(format!("{k}.lift: only an ankle_by swing lifts"));
                        }
                        SwingPath::Joints(LimbPath::Polyline(Polyline::new(
                            self.waypoints(k, l, points)?,
                            duration,
                        )))
                    }
                    (None, Some(by)) => SwingPath::Ankle(AnkleSwing {
                        by: vector(&format!("{k}.ankle_by"), *by, limits::SIZE)?,
                        lift: within(&format!("{k}.lift"), lift.unwrap_or(0.0), 0.0, limits::SIZE)?,
                        duration,
                    }),
                    _ => {
                        return Err(format!(
                            "{k}: a swing has exactly one of joints and ankle_by"
                        ))
                    }
                };
                Step::Swing {
                    limb: l,
                    path,
                    settle: settle
                        .map(|st| self.settle(&format!("{k}.settle"), st))
                        .transpose()?,
                    approach: None,
                }
            }
            StepMsg::Attach {
                limb,
                timeout,
                target,
            } => Step::Attach {
                limb: self.limb(&format!("{k}.limb"), limb)?,
                timeout: self.time(&format!("{k}.timeout"), *timeout)?,
                creep: None,
                target: target
                    .map(|t| vector(&format!("{k}.target"), t, limits::DISTANCE))
                    .transpose()?,
            },
        })
    }

    fn body_goal(
        &self,
        k: &str,
        by: Option<[f64; 3]>,
        unload: &Option<String>,
        margin: Option<f64>,
        centroid: Option<bool>,
        pose: &Option<Pose>,
    ) -> Checked<BodyGoal> {
        let centroid = centroid == Some(true);
        let goals = [by.is_some(), unload.is_some(), centroid, pose.is_some()];
        if goals.iter().filter(|g| **g).count() != 1 {
            return Err(format!(
                "{k}: a shift has exactly one of by, unload, centroid = true and pose"
            ));
        }
        if margin.is_some() && unload.is_none() {
            return Err(format!("{k}.margin: only an unload shift has a margin"));
        }
        Ok(if let Some(b) = by {
            BodyGoal::By(vector(&format!("{k}.by"), b, limits::SIZE)?)
        } else if let Some(u) = unload {
            BodyGoal::Unload {
                limb: self.limb(&format!("{k}.unload"), u)?,
                margin: within(
                    &format!("{k}.margin"),
                    margin.unwrap_or(0.0),
                    -limits::SIZE,
                    limits::SIZE,
                )?,
            }
        } else if let Some(p) = pose {
            BodyGoal::Pose(self.pose(&format!("{k}.pose"), p)?)
        } else {
            BodyGoal::Centroid
        })
    }

    /// A joint swing's waypoints after the limb's commanded joints.
    fn waypoints(&self, k: &str, limb: usize, points: &[Vec<f64>]) -> Checked<Vec<[f64; 3]>> {
        if points.is_empty() || points.len() > MAX_WAYPOINTS {
            return Err(format!(
                "{k}.joints: {} waypoints, 1 to {MAX_WAYPOINTS} allowed",
                points.len()
            ));
        }
        let worm = self.model.limbs[limb].worm;
        let mut out = vec![worm.map(|j| self.targets[j])];
        for (i, p) in points.iter().enumerate() {
            let key = format!("{k}.joints[{i}]");
            let [a, b, c] = p[..] else {
                return Err(format!(
                    "{key}: {} angles, the limb has 3 driven joints (yaw, pitch, knee)",
                    p.len()
                ));
            };
            let mut w = [a, b, c];
            for (n, (&j, v)) in worm.iter().zip(w.iter_mut()).enumerate() {
                let jt = &self.model.joints[j];
                *v = within(&format!("{key}[{n}] ({})", jt.name), *v, jt.lower, jt.upper)?;
            }
            out.push(w);
        }
        Ok(out)
    }

    fn settle(&self, k: &str, s: SettleMsg) -> Checked<Settle> {
        Ok(Settle {
            tolerance: within(
                &format!("{k}.tolerance"),
                s.tolerance,
                0.0,
                std::f64::consts::PI,
            )?,
            timeout: s
                .timeout
                .map(|t| self.time(&format!("{k}.timeout"), t))
                .transpose()?,
        })
    }
}
