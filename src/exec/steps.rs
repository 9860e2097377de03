//! How the executor starts each kind of step and carries it on, tick by tick.

use super::*;

impl Executor {
    /// Starts a step: resolves what it needs from where the plan is now.
    pub(super) fn begin(
        &mut self,
        model: &RobotModel,
        obs: &Observation,
        step: Step,
        out: &mut Output,
    ) -> (Active, StepLabel) {
        let t = obs.time;
        let base = self.base.unwrap_or(obs.base);
        let name = |l: usize| model.limbs[l].name.clone();
        match step {
            Step::Shift {
                goal,
                duration,
                blend,
            } => {
                let to = goal.resolve(model, obs, &base, &self.targets);
                let label = StepLabel::Shift {
                    distance: (to.translation.vector - base.translation.vector).norm(),
                    angle: base.rotation.angle_to(&to.rotation),
                    duration,
                };
                (
                    Active::Shift {
                        from: base,
                        to,
                        start: t,
                        duration,
                        blend,
                    },
                    label,
                )
            }
            Step::Release { limb } => {
                out.cups.push(CupCommand::Release(limb));
                self.held[limb] = false;
                (
                    Active::Wait {
                        start: t,
                        duration: 0.0,
                    },
                    StepLabel::Release { limb: name(limb) },
                )
            }
            Step::Wait { duration } => (
                Active::Wait { start: t, duration },
                StepLabel::Wait { duration },
            ),
            Step::Swing {
                limb,
                path,
                settle,
                approach,
            } => {
                let path = match path {
                    SwingPath::Joints(p) => p,
                    SwingPath::Ankle(a) => {
                        let poses = kin::forward(model, &base, &self.targets);
                        let start = poses[model.limbs[limb].cup_link].translation.vector;
                        let normal = obs.cups[limb].normal.unwrap_or(obs.up);
                        self.set_down = Some(start + a.by - normal * model.cup_geom.face_offset);
                        LimbPath::Ankle(AnklePath {
                            start,
                            goal: start + a.by,
                            normal,
                            lift: a.lift,
                            duration: a.duration,
                        })
                    }
                };
                let label = StepLabel::Swing {
                    limb: name(limb),
                    duration: path.duration(),
                };
                (
                    Active::Swing {
                        state: SwingState {
                            limb,
                            path,
                            s: 0.0,
                            offset: [0.0; 3],
                            approach,
                            base,
                        },
                        settle,
                        ended: None,
                    },
                    label,
                )
            }
            Step::Attach {
                limb,
                timeout,
                creep,
                target,
            } => {
                out.cups.push(CupCommand::Arm(limb));
                (
                    Active::Attach {
                        limb,
                        start: t,
                        timeout,
                        creep,
                        target: target.or(self.set_down),
                    },
                    StepLabel::Attach { limb: name(limb) },
                )
            }
        }
    }

    /// Advances the active step by one tick (`dt` s since the last); whether it finished.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn advance(
        &mut self,
        model: &RobotModel,
        problem: &Problem,
        planner: &mut dyn Planner,
        termination: &dyn Fn() -> Termination,
        dt: f64,
        first: bool,
        out: &mut Output,
    ) -> bool {
        let obs = problem.start;
        let t = obs.time;
        let Some(active) = self.active.take() else {
            return true;
        };
        let (finished, keep) = match active {
            Active::Shift {
                from,
                to,
                start,
                duration,
                blend,
            } => {
                let elapsed = t - start;
                let s = blend.at(elapsed / duration.max(1e-12));
                let done = elapsed >= duration - 1e-9;
                self.base = Some(if done {
                    to
                } else {
                    Isometry3::from_parts(
                        Translation3::from(from.translation.vector.lerp(&to.translation.vector, s)),
                        from.rotation.slerp(&to.rotation, s),
                    )
                });
                (
                    done,
                    Active::Shift {
                        from,
                        to,
                        start,
                        duration,
                        blend,
                    },
                )
            }
            Active::Wait { start, duration } => (
                t - start >= duration - 1e-9,
                Active::Wait { start, duration },
            ),
            Active::Swing {
                mut state,
                settle,
                mut ended,
            } => {
                let p = self.problem_now(problem);
                let control = planner.swing(&p, &mut state, &termination(), &mut out.report);
                let rate = match control {
                    SwingControl::Follow { rate } => rate,
                    SwingControl::Fail(why) => {
                        self.failed = Some(why);
                        0.0
                    }
                    SwingControl::Replan => {
                        // The limb holds where it is commanded; the planner is asked again.
                        self.queue.clear();
                        self.label = None;
                        return true;
                    }
                };
                let duration = state.path.duration();
                if !first {
                    state.s = (state.s + dt * rate).min(duration);
                }
                if let Err(why) = self.follow(model, &mut state) {
                    if self.failed.is_none() {
                        self.failed = Some(why);
                    }
                }
                let mut done = false;
                if state.s >= duration && self.failed.is_none() {
                    let at = *ended.get_or_insert(t);
                    done = match settle {
                        None => true,
                        Some(st) => {
                            let w = model.limbs[state.limb].worm;
                            w.iter()
                                .all(|&j| (obs.q[j] - self.targets[j]).abs() <= st.tolerance)
                                || st.timeout.is_some_and(|limit| t - at > limit)
                        }
                    };
                }
                (
                    done,
                    Active::Swing {
                        state,
                        settle,
                        ended,
                    },
                )
            }
            Active::Attach {
                limb,
                start,
                timeout,
                creep,
                target,
            } => {
                let holding = obs.cups[limb].holding();
                if let Some(c) = creep.filter(|_| !holding) {
                    let waited = t - start - c.after;
                    if waited > 0.0 {
                        let off = (c.standoff - c.speed * waited).max(-c.max_press);
                        let pt = c.flush + c.normal * off;
                        let base = self.base.unwrap_or(obs.base);
                        let local = base.inverse_transform_point(&Point3::from(pt)).coords;
                        let w = model.limbs[limb].worm;
                        let r = w.map(|j| self.targets[j]);
                        if let Ok(sol) = kin::leg_ik(model, limb, &local, &r) {
                            for (&j, v) in w.iter().zip(sol) {
                                self.targets[j] = v;
                            }
                        }
                    }
                }
                if !holding && t - start > timeout {
                    self.failed = Some(format!(
                        "cup {} did not grip within {timeout} s ({})",
                        model.limbs[limb].name,
                        obs.cups[limb]
                            .waiting
                            .as_deref()
                            .unwrap_or("vacuum building")
                    ));
                }
                (
                    holding,
                    Active::Attach {
                        limb,
                        start,
                        timeout,
                        creep,
                        target,
                    },
                )
            }
        };
        if !finished {
            self.active = Some(keep);
        }
        finished
    }

    /// Sets the swinging limb's targets from its path at the swing's clock, with the
    /// corrector's offset kept within the joint limits.
    pub(super) fn follow(
        &mut self,
        model: &RobotModel,
        state: &mut SwingState,
    ) -> Result<(), String> {
        let limb = &model.limbs[state.limb];
        let nominal: [f64; 3] = match &state.path {
            LimbPath::Spline(s) => {
                let v = s.at(state.s);
                [v[0], v[1], v[2]]
            }
            LimbPath::Polyline(p) => p.at(state.s),
            LimbPath::Ankle(a) => {
                let local = state
                    .base
                    .inverse_transform_point(&Point3::from(a.at(state.s)))
                    .coords;
                let r = limb.worm.map(|j| self.targets[j]);
                kin::leg_ik(model, state.limb, &local, &r).map_err(|e| {
                    format!(
                        "leg {} cannot follow its swing at {:.2} s of {:.2} s: {e}",
                        limb.name, state.s, a.duration
                    )
                })?
            }
        };
        for (k, &j) in limb.worm.iter().enumerate() {
            let jt = &model.joints[j];
            // The bend never drives a joint past its limit.
            let v = (nominal[k] + state.offset[k]).clamp(jt.lower, jt.upper);
            state.offset[k] = v - nominal[k];
            self.targets[j] = v;
        }
        Ok(())
    }
}
