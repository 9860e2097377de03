//! Method B's first grade: eq. 12 evaluated as the paper writes it, and Step 2's
//! elimination of individuals that touch an obstacle, on climb_wall's move with the
//! sudden-obstacle scenario's ball known.

use nalgebra::{Isometry3, Vector3};
use rand::{Rng, SeedableRng};
use std::path::Path;
use trilimb::kin::check::{Checker, Environment, KnownObstacle};
use trilimb::kin::shape::shape_of;
use trilimb::model::{RobotModel, ShapeKind};
use trilimb::plan::two_grade::{first_grade, MoveProblem, TwoGradeParams};
use trilimb::scenario::Scenario;

struct Setup {
    model: RobotModel,
    sc: Scenario,
    env: Environment,
}

/// climb_wall with a ball of `radius` m at the sudden-obstacle scenario's place.
fn setup(radius: f64) -> Setup {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let sc = Scenario::load(&root.join("worlds/climb_wall.toml")).unwrap();
    let model = RobotModel::load(&sc.model_path).unwrap();
    let planes = vec![
        (Vector3::z(), Vector3::zeros()),
        (-Vector3::x(), Vector3::new(0.30, 0.0, 0.0)),
    ];
    let ball = KnownObstacle {
        velocity: nalgebra::Vector3::zeros(),
        name: "ball".into(),
        shape: shape_of(&ShapeKind::Sphere { radius }),
        pose: Isometry3::translation(0.105, 0.0, 0.212),
    };
    Setup {
        env: Environment::new(planes, vec![ball]),
        model,
        sc,
    }
}

fn problem<'a>(s: &'a Setup, checker: &'a Checker<'a>) -> MoveProblem<'a> {
    let (base, q) = trilimb::kin::start_pose(&s.model, &s.sc.robot);
    let mv = &s.sc.task.climb.as_ref().unwrap().moves[0];
    MoveProblem::standing(
        &s.model,
        checker,
        &s.env,
        base,
        q,
        s.model.limb_id(&mv.limb).unwrap(),
        Vector3::from(mv.target),
        -Vector3::x(),
    )
}

#[test]
fn step_2_eliminates_every_individual_that_touches_an_obstacle() {
    // A large ball over the robot: many random objectives put a link into it.
    let s = setup(0.08);
    let checker = Checker::new(&s.model);
    let mp = problem(&s, &checker);
    let p = TwoGradeParams::default();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let (mut touched, mut kept) = (0, 0);
    for _ in 0..4000 {
        let genes: Vec<f64> = (0..9).map(|_| rng.random::<f64>()).collect();
        let o = mp.eval_genes(&p, &genes);
        // Checked again, independently of the evaluation's own bookkeeping.
        let report = checker.check(&o.base, &o.q, &s.env);
        if !report.obstacle_collisions.is_empty() {
            touched += 1;
            if o.fitness != 0.0 {
                kept += 1;
            }
        }
    }
    assert!(
        touched >= 200,
        "only {touched} individuals touched the ball"
    );
    assert_eq!(
        kept, 0,
        "{kept} of {touched} touching individuals kept a fitness"
    );
}

#[test]
fn eq_12_is_c_max_less_the_weighted_terms() {
    let s = setup(0.03);
    let checker = Checker::new(&s.model);
    let mp = problem(&s, &checker);
    let p = TwoGradeParams::default();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let (mut valid, mut invalid) = (0, 0);
    for _ in 0..2000 {
        let genes: Vec<f64> = (0..9).map(|_| rng.random::<f64>()).collect();
        let o = mp.eval_genes(&p, &genes);
        if o.touches_obstacle {
            continue;
        }
        let f1 = if o.valid() { 0.0 } else { 1.0 };
        let f3 = if o.distance.is_finite() {
            o.distance + p.w_tilt * o.tilt
        } else {
            p.c_max
        };
        let want = (p.c_max
            - (p.w_valid * f1 + p.w_collision * o.collision + p.w_distance * f3)
            - p.w_balance * o.balance)
            .max(0.0);
        assert!(
            (o.fitness - want).abs() < 1e-12,
            "fitness {} against eq. 12's {want}",
            o.fitness
        );
        if o.valid() {
            valid += 1;
        } else {
            invalid += 1;
        }
    }
    // Both branches of f1 were exercised.
    assert!(valid > 0 && invalid > 0, "valid {valid}, invalid {invalid}");
}

/// Steps 4–6 with `fill_new_popu`: there are exactly `new_popu` inner runs, each at most `inner_generations`
/// long and stopping at its first precise elite; the final GA then runs its own
/// `final_generations`, whatever the inner runs used.
#[test]
fn new_popu_is_filled_and_the_final_ga_runs_its_own_generations() {
    let s = setup(0.03);
    let checker = Checker::new(&s.model);
    let mp = problem(&s, &checker);
    for (new_popu, inner, last) in [(4, 50, 20), (3, 5, 7), (6, 2, 0)] {
        let p = TwoGradeParams {
            fill_new_popu: true,
            new_popu,
            inner_generations: inner,
            final_generations: last,
            ..TwoGradeParams::default()
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let fg = first_grade(&mp, &p, &mut rng);
        assert_eq!(fg.inner.len(), new_popu);
        let used: usize = fg.inner.iter().map(|r| r.generations).sum();
        assert_eq!(fg.generations.len(), used + last);
        for (k, r) in fg.inner.iter().enumerate() {
            assert!(r.generations >= 1 && r.generations <= inner);
            // A run stops early only at a precise elite, and its precise flag is its elite's.
            assert_eq!(r.precise, r.elite.precise(&p));
            if r.generations < inner {
                assert!(r.precise);
            }
            // Its generations carry its index as the phase.
            let of_run = fg.generations.iter().filter(|g| g.phase == k).count();
            assert_eq!(of_run, r.generations);
        }
        let final_phase = fg
            .generations
            .iter()
            .filter(|g| g.phase == new_popu)
            .count();
        assert_eq!(final_phase, last);
        assert_eq!(
            fg.precise_runs(),
            fg.inner.iter().filter(|r| r.precise).count()
        );
        // The final population descends from NEW POPU under the elitist model: its best is
        // at least as fit as the best inner elite.
        let best_inner = fg.inner.iter().map(|r| r.elite.fitness).fold(0.0, f64::max);
        assert!(fg.ranked[0].1.fitness >= best_inner);
    }
}

/// Step 4's precision requirement has tolerances: an elite a little over the peel budget
/// is precise within `precision_balance`, and not with a zero tolerance.
#[test]
fn the_precision_requirement_has_a_balance_tolerance() {
    let s = setup(0.03);
    let checker = Checker::new(&s.model);
    let mp = problem(&s, &checker);
    let p = TwoGradeParams {
        precision_balance: 0.05,
        ..TwoGradeParams::default()
    };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let fg = first_grade(&mp, &p, &mut rng);
    let o = &fg.ranked[0].1;
    let mut near = o.clone();
    near.distance = 0.5 * p.precision;
    near.tilt = 0.0;
    near.collision = 0.0;
    near.invalid.clear();
    near.balance = 0.5 * p.precision_balance;
    assert!(near.precise(&p));
    let strict = TwoGradeParams {
        precision_balance: 0.0,
        ..p
    };
    assert!(!near.precise(&strict));
    near.balance = 2.0 * p.precision_balance;
    assert!(!near.precise(&p));
}
