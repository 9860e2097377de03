//! Method B's first grade (paper eqs. 10–12, Steps 1–6): a GA over the objective
//! configuration of a move (the body pose and the moving limb's joints; the stance legs'
//! joints come from stance IK, so the holding cups never move).

use super::objective::{Invalid, Objective};
use super::params::TwoGradeParams;
pub use super::stance::{clearance_links, hold, two_cup_peel, StanceCup};
use crate::kin;
use crate::kin::check::{Checker, Environment};
use crate::model::RobotModel;
use crate::plan::{GenerationStat, Termination};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// What one move's first grade works with.
pub struct MoveProblem<'a> {
    pub model: &'a RobotModel,
    pub checker: &'a Checker<'a>,
    pub env: &'a Environment,
    /// Body pose at the start of the move and the joint angles (model order).
    pub base: Isometry3<f64>,
    pub q: Vec<f64>,
    pub limb: usize,
    pub target: Vector3<f64>,
    /// Outward normal of the surface the target is on.
    pub normal: Vector3<f64>,
    /// The holding cups other than the moving one.
    pub stance: Vec<StanceCup>,
    /// Where the moving cup's ankle starts (world) and the normal it lifts along.
    pub start_ankle: Vector3<f64>,
    pub start_normal: Vector3<f64>,
    /// The moving cup's world rotation while it still holds.
    pub start_rotation: UnitQuaternion<f64>,
    /// Up (opposite of gravity).
    pub up: Vector3<f64>,
}

impl<'a> MoveProblem<'a> {
    /// The first move of a climb from a standing pose with every cup holding where it
    /// stands (`base`, `q`: the body pose and joints; the target's surface normal given).
    #[allow(clippy::too_many_arguments)]
    pub fn standing(
        model: &'a RobotModel,
        checker: &'a Checker<'a>,
        env: &'a Environment,
        base: Isometry3<f64>,
        q: Vec<f64>,
        limb: usize,
        target: Vector3<f64>,
        normal: Vector3<f64>,
    ) -> MoveProblem<'a> {
        let up = Vector3::z();
        let poses = kin::forward(model, &base, &q);
        let cup = |l: usize| {
            let face = kin::cup_face(model, &poses, model.limbs[l].cup_link).0;
            StanceCup {
                limb: l,
                ankle: kin::ankle_over_face(model, &face, &up),
                face,
                normal: up,
                rotation: poses[model.limbs[l].cup_link].rotation,
            }
        };
        let mover = cup(limb);
        MoveProblem {
            model,
            checker,
            env,
            base,
            stance: (0..model.limbs.len())
                .filter(|&l| l != limb)
                .map(cup)
                .collect(),
            q,
            limb,
            target,
            normal,
            start_ankle: mover.ankle,
            start_normal: up,
            start_rotation: mover.rotation,
            up,
        }
    }
}

impl MoveProblem<'_> {
    /// Decodes genes (9 values in [0, 1]) into a body pose and joint vector.
    pub fn decode(&self, p: &TwoGradeParams, g: &[f64]) -> (Isometry3<f64>, Vec<f64>) {
        let s = |x: f64| 2.0 * x - 1.0;
        let a = p.body_angle_deg.to_radians();
        let t = self.base.translation.vector
            + Vector3::new(
                s(g[0]) * p.body_range,
                s(g[1]) * p.body_range,
                s(g[2]) * p.body_z_range,
            );
        let r = self.base.rotation
            * UnitQuaternion::from_euler_angles(s(g[3]) * a, s(g[4]) * a, s(g[5]) * a);
        let mut q = self.q.clone();
        let limb = &self.model.limbs[self.limb];
        for k in 0..3 {
            let jt = &self.model.joints[limb.worm[k]];
            q[limb.worm[k]] = jt.lower + g[6 + k].clamp(0.0, 1.0) * (jt.upper - jt.lower);
        }
        for &j in &limb.ankle {
            q[j] = 0.0;
        }
        (Isometry3::from_parts(Translation3::from(t), r), q)
    }

    /// Genes of a configuration (the inverse of `decode`, for the moving joints only; the
    /// body genes at the middle of their ranges).
    pub fn encode_joints(&self, q: &[f64]) -> [f64; 3] {
        let limb = &self.model.limbs[self.limb];
        std::array::from_fn(|k| {
            let jt = &self.model.joints[limb.worm[k]];
            ((q[limb.worm[k]] - jt.lower) / (jt.upper - jt.lower)).clamp(0.0, 1.0)
        })
    }

    /// Stance IK for every holding leg at `base`, in place.
    fn stance(&self, base: &Isometry3<f64>, q: &mut [f64]) -> Result<(), Invalid> {
        hold(self.model, base, &self.stance, q)
            .map(|_| ())
            .map_err(|(l, failure)| Invalid::Stance {
                limb: self.model.limbs[l].name.clone(),
                failure,
                before_release: false,
            })
    }

    /// The moving cup as it holds at the start of the move.
    pub(super) fn mover(&self) -> StanceCup {
        StanceCup {
            limb: self.limb,
            ankle: self.start_ankle,
            face: self.start_ankle - self.start_normal * self.model.cup_geom.face_offset,
            normal: self.start_normal,
            rotation: self.start_rotation,
        }
    }

    /// How far the stance ankles bend (rad, the largest of any ankle joint; stance IK has
    /// set them in `q`) and the peel moment (N·m) with the moving cup free, for link
    /// `poses`.
    pub(super) fn stance_state(
        &self,
        poses: &[Isometry3<f64>],
        q: &[f64],
        p: &TwoGradeParams,
    ) -> (f64, f64) {
        let bend = self
            .stance
            .iter()
            .flat_map(|c| self.model.limbs[c.limb].ankle)
            .map(|j| q[j].abs())
            .fold(0.0, f64::max);
        let faces: Vec<Vector3<f64>> = self.stance.iter().map(|s| s.face).collect();
        (
            bend,
            two_cup_peel(self.model, poses, &faces, &self.up, p.gravity),
        )
    }

    /// eq. 12 (+ our balance term) for a body pose and joint vector.
    pub fn evaluate(&self, p: &TwoGradeParams, base: &Isometry3<f64>, q0: &[f64]) -> Objective {
        kin::work::evaluation();
        let mut q = q0.to_vec();
        let mut o = Objective {
            base: *base,
            q: Vec::new(),
            collision: 0.0,
            distance: f64::INFINITY,
            tilt: std::f64::consts::PI,
            balance: 0.0,
            fitness: 0.0,
            invalid: Vec::new(),
            touches_obstacle: false,
        };
        if let Err(e) = self.stance(base, &mut q) {
            o.invalid.push(e);
            o.q = q;
            o.fitness = self.fitness(p, &o);
            return o;
        }
        let limb = &self.model.limbs[self.limb];
        let poses = kin::forward(self.model, base, &q);
        let (face, axis) = kin::cup_face(self.model, &poses, limb.cup_link);
        o.distance = (face - self.target).norm();
        o.tilt = axis.dot(&-self.normal).clamp(-1.0, 1.0).acos();
        // The tilt that counts is the one after the snap onto the target (leg IK of the
        // exact wall point from this body pose), since that is where the cup will go.
        let wall_ankle = kin::ankle_over_face(self.model, &self.target, &self.normal);
        let local = base
            .inverse_transform_point(&Point3::from(wall_ankle))
            .coords;
        let w = limb.worm;
        if let Ok(s) = kin::leg_ik(self.model, self.limb, &local, &[q[w[0]], q[w[1]], q[w[2]]]) {
            let mut qs = q.clone();
            for (&j, v) in w.iter().zip(s) {
                qs[j] = v;
            }
            let ps = kin::forward(self.model, base, &qs);
            let axis = kin::cup_face(self.model, &ps, limb.cup_link).1;
            o.tilt = o.tilt.max(axis.dot(&-self.normal).clamp(-1.0, 1.0).acos());
            if -s[2] < p.min_knee_deg.to_radians() {
                o.invalid.push(Invalid::KneeStraight {
                    deg: -s[2].to_degrees(),
                    min_deg: p.min_knee_deg,
                });
            }
        }
        let report = self.checker.check_poses(&poses, &q, self.env);
        o.touches_obstacle = !report.obstacle_collisions.is_empty();
        let (bend, peel) = self.stance_state(&poses, &q, p);
        if bend > p.ankle_max_deg.to_radians() {
            o.invalid.push(Invalid::AnkleBend {
                deg: bend.to_degrees(),
                before_release: false,
            });
        }
        if let Some(c) = report.clearance {
            o.collision += (p.clearance - c.distance).max(0.0);
        }
        if !report.valid() {
            o.invalid.push(Invalid::Check(Box::new(report)));
        }
        let gap =
            self.checker
                .surface_gap(&poses, &clearance_links(self.model, self.limb), self.env);
        o.collision += (p.clearance - gap).max(0.0);
        o.balance = (peel - p.peel_budget).max(0.0);
        // At the end of the weight shift the moving cup still holds where it stood.
        let mut all = self.stance.clone();
        all.push(self.mover());
        let mut qh = q.clone();
        match hold(self.model, base, &all, &mut qh) {
            Ok(b) if b <= p.ankle_max_deg.to_radians() => {}
            Ok(b) => o.invalid.push(Invalid::AnkleBend {
                deg: b.to_degrees(),
                before_release: true,
            }),
            Err((l, failure)) => o.invalid.push(Invalid::Stance {
                limb: self.model.limbs[l].name.clone(),
                failure,
                before_release: true,
            }),
        }
        // The cup just lifted off, with the body already here.
        let lifted = self.start_ankle + self.start_normal * p.lift;
        let local = base.inverse_transform_point(&Point3::from(lifted)).coords;
        match kin::leg_ik(self.model, self.limb, &local, &[q[w[0]], q[w[1]], q[w[2]]]) {
            Ok(s) => {
                let mut ql = q.clone();
                for (&j, v) in w.iter().zip(s) {
                    ql[j] = v;
                }
                let lp = kin::forward(self.model, base, &ql);
                let (_, peel_lifted) = self.stance_state(&lp, &ql, p);
                o.balance += (peel_lifted - p.peel_budget).max(0.0);
            }
            Err(e) => o.invalid.push(Invalid::LiftedOutOfReach(e)),
        }
        o.q = q;
        o.fitness = self.fitness(p, &o);
        o
    }

    /// eq. 12: C_max − (w1 f1 + w2 f2 + w3 f3) − w_b f4, floored at 0.
    fn fitness(&self, p: &TwoGradeParams, o: &Objective) -> f64 {
        let f1 = if o.valid() { 0.0 } else { 1.0 };
        let f3 = if o.distance.is_finite() {
            o.distance + p.w_tilt * o.tilt
        } else {
            p.c_max
        };
        (p.c_max
            - (p.w_valid * f1 + p.w_collision * o.collision + p.w_distance * f3)
            - p.w_balance * o.balance)
            .max(0.0)
    }

    /// The individual of genes `g`, evaluated; Step 2 eliminates (fitness 0) an
    /// individual whose body or limbs touch or pierce a known obstacle.
    pub fn eval_genes(&self, p: &TwoGradeParams, g: &[f64]) -> Objective {
        let (base, q) = self.decode(p, g);
        let mut o = self.evaluate(p, &base, &q);
        if o.touches_obstacle {
            o.fitness = 0.0;
        }
        o
    }
}

/// The first grade's result.
#[derive(Debug, Clone)]
pub struct FirstGrade {
    /// Final population, fittest first: (genes, evaluation).
    pub ranked: Vec<(Vec<f64>, Objective)>,
    /// One entry per generation (Fig. 9); `phase` is the inner run (the final GA has the
    /// index after the last inner run).
    pub generations: Vec<GenerationStat>,
    /// The inner runs (Steps 1–4), one per individual of NEW POPU, in order.
    pub inner: Vec<InnerRun>,
    /// The termination condition cut the search short.
    pub stopped: bool,
}

/// One inner run of the first grade.
#[derive(Debug, Clone)]
pub struct InnerRun {
    /// Generations it ran (at most `inner_generations`).
    pub generations: usize,
    /// Its elite met the precision requirement (it stopped there).
    pub precise: bool,
    /// Its elite, the individual it put into NEW POPU.
    pub elite: Objective,
}

impl FirstGrade {
    /// Inner runs whose elite met the precision requirement.
    pub fn precise_runs(&self) -> usize {
        self.inner.iter().filter(|r| r.precise).count()
    }
}

/// The first-grade GA (Steps 1–6), with no budget.
pub fn first_grade(mp: &MoveProblem, p: &TwoGradeParams, rng: &mut ChaCha8Rng) -> FirstGrade {
    first_grade_until(mp, p, rng, &Termination::default())
}

/// The first-grade GA (Steps 1–6) under `term`, checked before every individual's
/// evaluation: a search that must stop returns what it has ranked so far (at least the
/// individual that keeps the limb where it is), with [`FirstGrade::stopped`] set.
pub fn first_grade_until(
    mp: &MoveProblem,
    p: &TwoGradeParams,
    rng: &mut ChaCha8Rng,
    term: &Termination,
) -> FirstGrade {
    let stopped = std::cell::Cell::new(false);
    let go_on = || {
        if !stopped.get() && term.should_stop() {
            stopped.set(true);
        }
        !stopped.get()
    };
    let n = p.population.max(2);
    let dims = 9;
    let random =
        |rng: &mut ChaCha8Rng| -> Vec<f64> { (0..dims).map(|_| rng.random::<f64>()).collect() };
    // The start configuration's joints are one gene pattern worth having.
    let start_joints = mp.encode_joints(&mp.q);
    let mut stats = Vec::new();
    let mut used = 0usize;
    let mut new_popu: Vec<(Vec<f64>, Objective)> = Vec::new();
    let mut inner = Vec::new();
    let mut run = 0usize;
    let evolve = |pop: &mut Vec<(Vec<f64>, Objective)>,
                  rng: &mut ChaCha8Rng,
                  stats: &mut Vec<GenerationStat>,
                  run: usize,
                  generation: usize,
                  sigma: f64| {
        let elite = pop[best(pop)].clone();
        // Reproduction in proportion to fitness above the generation's worst (windowing:
        // with eq. 12's fitness near C_max for every fair individual, plain proportions
        // would barely prefer the best).
        let f_min = pop.iter().map(|x| x.1.fitness).fold(f64::MAX, f64::min);
        let inds: Vec<crate::plan::ga::Individual<f64>> = pop
            .iter()
            .map(|(g, o)| crate::plan::ga::Individual {
                genes: g.clone(),
                fitness: o.fitness - f_min + 1e-9,
            })
            .collect();
        let mut next = crate::plan::ga::reproduce_proportional(&inds, n, rng);
        crate::plan::ga::crossover_pool(&mut next, p.pc, rng);
        let mut fresh: Vec<(Vec<f64>, Objective)> = Vec::with_capacity(n);
        for ind in next {
            if !go_on() {
                break;
            }
            let mut g = ind.genes;
            for x in g.iter_mut() {
                if rng.random_bool(p.pm) {
                    *x = (*x + sigma * normal(rng)).clamp(0.0, 1.0);
                }
            }
            let o = mp.eval_genes(p, &g);
            fresh.push((g, o));
        }
        // Elitist model: the best so far replaces the worst of the new generation (a
        // generation cut short by the budget keeps it beside what it evaluated).
        let worst = fresh
            .iter()
            .enumerate()
            .min_by(|a, b| a.1 .1.fitness.total_cmp(&b.1 .1.fitness))
            .map(|(i, _)| i);
        match worst {
            Some(w) if fresh.len() == n => fresh[w] = elite,
            _ => fresh.push(elite),
        }
        *pop = fresh;
        let f: Vec<f64> = pop.iter().map(|x| x.1.fitness).collect();
        stats.push(GenerationStat {
            phase: run,
            generation,
            best: f.iter().copied().fold(f64::MIN, f64::max),
            mean: f.iter().sum::<f64>() / f.len() as f64,
            worst: f.iter().copied().fold(f64::MAX, f64::min),
            pc: p.pc,
            pm: p.pm,
            rules: Vec::new(),
            aborted: pop.iter().filter(|x| !x.1.valid()).count(),
        });
    };
    // Steps 1-4. With `fill_new_popu` there is one inner run per place in NEW POPU, each
    // going until its elite meets the precision requirement or `inner_generations` have
    // passed; without it the inner runs share `generations` − `final_generations`.
    let inner_budget = if p.fill_new_popu {
        usize::MAX
    } else {
        p.generations.saturating_sub(p.final_generations)
    };
    while new_popu.len() < p.new_popu.max(1) && used < inner_budget && (run == 0 || go_on()) {
        // Step 1: a random POPU (one individual keeps the limb where it is; it is
        // evaluated even when the budget has run out, so there is always a best so far).
        let mut pop: Vec<(Vec<f64>, Objective)> = Vec::with_capacity(n);
        for i in 0..n {
            if i > 0 && !go_on() {
                break;
            }
            let mut g = random(rng);
            if i == 0 {
                g[..6].iter_mut().for_each(|x| *x = 0.5);
                g[6..].copy_from_slice(&start_joints);
            }
            let o = mp.eval_genes(p, &g);
            pop.push((g, o));
        }
        let mut precise = false;
        let mut generations = 0;
        while generations < p.inner_generations.max(1) && used < inner_budget && go_on() {
            evolve(&mut pop, rng, &mut stats, run, used, p.mutation_sigma);
            used += 1;
            generations += 1;
            if pop[best(&pop)].1.precise(p) {
                precise = true;
                break;
            }
        }
        let elite = pop[best(&pop)].clone();
        inner.push(InnerRun {
            generations,
            precise,
            elite: elite.1.clone(),
        });
        new_popu.push(elite);
        run += 1;
    }
    // Step 5: NEW POPU seeds the final GA, filled up by its own offspring.
    let mut pop = new_popu.clone();
    while pop.len() < n && go_on() {
        let a = &new_popu[rng.random_range(0..new_popu.len())].0;
        let b = &new_popu[rng.random_range(0..new_popu.len())].0;
        let cut = rng.random_range(1..dims);
        let mut g: Vec<f64> = a[..cut].iter().chain(&b[cut..]).copied().collect();
        for x in g.iter_mut() {
            if rng.random_bool(p.pm) {
                *x = (*x + p.mutation_sigma * normal(rng)).clamp(0.0, 1.0);
            }
        }
        let o = mp.eval_genes(p, &g);
        pop.push((g, o));
    }
    // Step 6: the final GA runs its own `final_generations` (without `fill_new_popu`, at
    // least that many, on to generation `generations`).
    let total = if p.fill_new_popu {
        used + p.final_generations
    } else {
        p.generations.max(used + p.final_generations)
    };
    while used < total && go_on() {
        evolve(
            &mut pop,
            rng,
            &mut stats,
            run,
            used,
            p.mutation_sigma * p.final_sigma_scale,
        );
        used += 1;
    }
    // Step 6: the elite after the last generation (and the rest, fittest first).
    pop.sort_by(|a, b| b.1.fitness.total_cmp(&a.1.fitness));
    FirstGrade {
        ranked: pop,
        generations: stats,
        inner,
        stopped: stopped.get(),
    }
}

fn best(pop: &[(Vec<f64>, Objective)]) -> usize {
    let mut b = 0;
    for (i, x) in pop.iter().enumerate() {
        if x.1.fitness > pop[b].1.fitness {
            b = i;
        }
    }
    b
}

/// A standard normal draw (Box–Muller).
fn normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(1e-12);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}
