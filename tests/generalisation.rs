//! The generalisation sweep's draws (`[randomize] moving` and `wall_offset`) and its
//! per-category report: what a seed draws changes the scenario it runs, and the table
//! counts the runs it was given.

mod common;

use std::path::Path;
use trilimb::batch::sweep::{categories, RunLine, CATEGORY_BINS};
use trilimb::scenario::Scenario;

fn sweep() -> Scenario {
    Scenario::load(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/sweeps/climb_generalisation.toml"),
    )
    .unwrap()
}

/// The sweep with `[task.two_grade] max_replans` set to `n`.
fn sweep_with_max_replans(n: usize) -> Scenario {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/sweeps/climb_generalisation.toml");
    let key = format!("max_replans = {n}");
    let text = std::fs::read_to_string(&path).unwrap().replacen(
        "exec_speed = 0.1\n",
        &format!("exec_speed = 0.1\n{key}\n"),
        1,
    );
    assert!(text.contains(&key));
    Scenario::parse(&path, text).unwrap()
}

#[test]
fn wall_offset_moves_the_wall_and_what_sits_on_it() {
    let base = sweep();
    let x0 = base.world.wall.as_ref().unwrap().x;
    let ball0 = base.obstacles[0].xyz;
    let mut offsets = Vec::new();
    for seed in 0..40 {
        let d = base.drawn(seed);
        let off = d.wall_offset.expect("the sweep draws a wall offset");
        assert!((-0.03..=0.03).contains(&off), "seed {seed}: {off}");
        offsets.push(off);
        let sc = base.for_seed(seed);
        let x = sc.world.wall.as_ref().unwrap().x;
        assert!((x - (x0 + off)).abs() < 1e-12, "seed {seed}: wall at {x}");
        let target = sc.task.climb.as_ref().unwrap().moves[0].target;
        assert!(
            (target[0] - x).abs() < 1e-12,
            "seed {seed}: target {target:?}"
        );
        let on = &sc.criteria.cup_on.as_ref().unwrap()[0];
        assert!(
            (on.target[0] - x).abs() < 1e-12,
            "seed {seed}: cup_on {:?}",
            on.target
        );
        // The obstacle is not on the wall: only its own draws move it.
        let p = d.position_offset.unwrap();
        for k in 0..3 {
            assert!((sc.obstacles[0].xyz[k] - (ball0[k] + p[k])).abs() < 1e-12);
        }
    }
    // Nearer and farther walls both occur.
    assert!(offsets.iter().any(|&o| o < -0.01) && offsets.iter().any(|&o| o > 0.01));
}

#[test]
fn a_still_run_has_a_still_obstacle() {
    let base = sweep();
    let (mut still, mut moving) = (0, 0);
    for seed in 0..200 {
        let d = base.drawn(seed);
        let sc = base.for_seed(seed);
        match d.moving {
            Some(true) => {
                moving += 1;
                let v = d.velocity.expect("a moving run draws a velocity");
                let path = &sc.obstacles[0].path;
                assert_eq!(path.len(), 2, "seed {seed}");
                let dt = path[1].t - path[0].t;
                for (k, vk) in v.iter().enumerate() {
                    let got = (path[1].xyz[k] - path[0].xyz[k]) / dt;
                    assert!((got - vk).abs() < 1e-9, "seed {seed}: axis {k}");
                }
            }
            Some(false) => {
                still += 1;
                assert!(d.velocity.is_none(), "seed {seed}");
                assert!(sc.obstacles[0].path.is_empty(), "seed {seed}");
            }
            None => panic!("the sweep draws moving"),
        }
    }
    // moving = 0.5: 200 draws land within 100 ± 3.5 standard deviations.
    assert!(
        (65..=135).contains(&moving),
        "{moving} moving, {still} still"
    );
}

#[test]
fn the_new_keys_leave_the_older_draws_of_a_seed_as_they_were() {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/sweeps/climb_generalisation.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let without = text
        .lines()
        .filter(|l| !l.starts_with("moving =") && !l.starts_with("wall_offset ="))
        .collect::<Vec<_>>()
        .join("\n");
    assert_ne!(text.trim(), without.trim());
    let old = Scenario::parse(&path, without).unwrap();
    let new = Scenario::parse(&path, text).unwrap();
    for seed in 0..20 {
        let (a, b) = (old.drawn(seed), new.drawn(seed));
        assert_eq!(a.obstacle_shape, b.obstacle_shape);
        assert_eq!(a.obstacle_scale, b.obstacle_scale);
        assert_eq!(a.spawn_delay, b.spawn_delay);
        assert_eq!(a.position_offset, b.position_offset);
        assert_eq!(a.perception_latency, b.perception_latency);
        assert_eq!(a.friction, b.friction);
        assert!(a.moving.is_none() && a.wall_offset.is_none());
        // A moving run keeps the velocity the older file drew.
        if b.moving == Some(true) {
            assert_eq!(a.velocity, b.velocity);
        }
    }
}

#[test]
fn moving_needs_a_velocity_and_wall_offset_a_wall() {
    let path = Path::new("worlds/broken.toml");
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/sweeps/climb_generalisation.toml"),
    )
    .unwrap();
    let cases = [
        (text.replace("velocity = [-0.03, 0.03]\n", ""), "randomize.moving"),
        (text.replace("moving = 0.5", "moving = 1.5"), "randomize.moving"),
        (
            text.replace("wall_offset = [-0.03, 0.03]", "wall_offset = [0.03, -0.03]"),
            "randomize.wall_offset",
        ),
        (
            text.replace("[world.wall]\nx = 0.30\n", "")
                .replace("cup_on = [{ limb = \"a\", surface = \"wall\", target = [0.30, 0.0, 0.18], tolerance = 0.005 }]\n", ""),
            "randomize.wall_offset",
        ),
    ];
    for (bad, key) in cases {
        assert_ne!(bad, text, "the case did not change the file ({key})");
        match Scenario::parse(path, bad) {
            Ok(_) => panic!("accepted a bad {key}"),
            Err(e) => {
                assert!(e.is_bad_input());
                let m = e.to_string();
                assert!(m.contains(key) && m.contains("worlds/broken.toml"), "{m}");
            }
        }
    }
}

fn line(seed: u64, passed: bool, drawn: serde_json::Value) -> RunLine {
    serde_json::from_value(serde_json::json!({
        "scenario": "s", "planner": "two_grade", "seed": seed, "drawn": drawn,
        "status": if passed { "pass" } else { "fail" }, "passed": passed,
        "failed": [], "measured": [], "sim_time": 1.0, "time_to_goal": null,
        "min_clearance": null, "log": null, "timing": {"wall": 1.0, "plan_median": null}
    }))
    .unwrap()
}

#[test]
fn the_category_table_counts_each_run_once_per_category() {
    use serde_json::json;
    let lines = vec![
        line(
            0,
            true,
            json!({"obstacle_shape": ["box"], "moving": true, "wall_offset": -0.03}),
        ),
        line(
            1,
            false,
            json!({"obstacle_shape": ["box", "box"], "moving": false, "wall_offset": 0.0}),
        ),
        line(
            2,
            true,
            json!({"obstacle_shape": ["sphere"], "moving": false, "wall_offset": 0.03}),
        ),
        line(
            3,
            false,
            json!({"obstacle_shape": ["capsule"], "moving": true, "wall_offset": 0.029}),
        ),
    ];
    let t = categories(&lines);
    let get = |k: &str| t.iter().find(|(n, _)| n == k).map(|(_, v)| *v);
    assert_eq!(get("obstacle_shape=box"), Some((1, 2)));
    assert_eq!(get("obstacle_shape=sphere"), Some((1, 1)));
    assert_eq!(get("obstacle_shape=capsule"), Some((0, 1)));
    assert_eq!(get("moving=true"), Some((1, 2)));
    assert_eq!(get("moving=false"), Some((1, 2)));
    // Three equal bins of [-0.03, 0.03], low to high, the top one closed.
    let bins: Vec<_> = t
        .iter()
        .filter(|(n, _)| n.starts_with("wall_offset"))
        .collect();
    assert_eq!(CATEGORY_BINS, 3);
    assert_eq!(bins.len(), 3, "{bins:?}");
    assert_eq!(bins[0].1, (1, 1));
    assert_eq!(bins[1].1, (0, 1));
    assert_eq!(bins[2].1, (1, 2));
    assert!(bins[0].0.contains("-0.030") && bins[2].0.ends_with(']'));
}

/// An obstacle that vanishes while the second grade holds the limb bent: the second grade
/// hands the swing back (phase 3) at once. Before, the spline ran on with the bend still
/// added, with no check of the cup against the wall (the generalisation sweep's seed 6
/// drove the cup into the wall 126 mm off its target and tore a stance cup off).
#[test]
fn phase_three_follows_an_obstacle_that_vanishes_during_phase_two() {
    use trilimb::plan::{ClimbPhase, PlanEvent};
    use trilimb::run::EventKind;
    use trilimb::sim::SimEvent;
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut sc = Scenario::load(&root.join("worlds/climb_wall_sudden_obstacle.toml")).unwrap();
    let ball = &mut sc.obstacles[0];
    ball.spawn_jitter = 0.0;
    ball.despawn = Some(ball.spawn + 1.5);
    let m = trilimb::model::RobotModel::load(&sc.model_path).unwrap();
    for r in common::run_seeds(&m, &sc, &[0, 1]) {
        let at = |want: &dyn Fn(&EventKind) -> bool| common::event_times(&r, want);
        let gone = at(&|k| matches!(k, EventKind::Sim(SimEvent::ObstacleDespawned { .. })));
        let two = at(&|k| {
            matches!(
                k,
                EventKind::Plan(PlanEvent::SwingPhase {
                    phase: ClimbPhase::Two,
                    ..
                })
            )
        });
        let three = at(&|k| {
            matches!(
                k,
                EventKind::Plan(PlanEvent::SwingPhase {
                    phase: ClimbPhase::Three,
                    ..
                })
            )
        });
        assert_eq!(gone.len(), 1, "seed {}", r.seed);
        assert!(
            two.len() == 1 && two[0] < gone[0],
            "seed {}: {two:?} {gone:?}",
            r.seed
        );
        // Phase 2 was still on when the ball vanished, and phase 3 came within 0.2 s.
        assert_eq!(three.len(), 1, "seed {}: {three:?}", r.seed);
        assert!(
            three[0] >= gone[0] && three[0] < gone[0] + 0.2,
            "seed {}: vanished at {}, phase 3 at {}",
            r.seed,
            gone[0],
            three[0]
        );
        assert!(r.verdict.passed(), "seed {}", r.seed);
    }
}

/// Finding 5 of issue #15: an obstacle by the objective's approach (every approach knot
/// within 10 mm of it) makes phase 3 re-plan the goal at once, not after a timeout: the
/// cup goes back to where it stood and grips, the robot waits in the three-cup stance
/// while the first grade finds no valid path with the obstacle known, and climbs once it
/// has left. The goal re-plan is on here (`max_replans = 1`; off by default, README).
/// The run is given 50 s instead of the file's 40: after the ball leaves at 20 s the move
/// is planned again at the next poll (22.0 s), and the shift, release and 14.6 s swing
/// bring the cup to the wall at 39.1 s, too late to grip within 40 s (the bundled run has
/// no re-plan; issue #26 names the slow recovery).
#[test]
fn an_obstacle_at_the_approach_re_plans_the_goal_at_once() {
    use trilimb::plan::{ClimbPhase, PlanEvent};
    use trilimb::run::EventKind;
    use trilimb::sim::SimEvent;
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let path = root.join("worlds/climb_wall_sudden_obstacle.toml");
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replacen(
            "exec_speed = 0.1\n",
            "exec_speed = 0.1\nmax_replans = 1\n",
            1,
        )
        .replacen(
            "spawn = 5.0\nspawn_jitter = 2.0\nxyz = [0.105, 0.0, 0.212]",
            "spawn = 6.0\ndespawn = 20.0\nxyz = [0.24, 0.0, 0.20]",
            1,
        )
        .replacen("duration = 40.0\n", "duration = 50.0\n", 1);
    assert!(text.contains("max_replans = 1") && text.contains("despawn = 20.0"));
    assert!(text.contains("duration = 50.0"));
    let sc = Scenario::parse(&path, text).unwrap();
    let m = trilimb::model::RobotModel::load(&sc.model_path).unwrap();
    let r = common::run_seeds(&m, &sc, &[1]).remove(0);
    let at = |want: &dyn Fn(&EventKind) -> bool| common::event_times(&r, want);
    let two = at(&|k| {
        matches!(
            k,
            EventKind::Plan(PlanEvent::SwingPhase {
                phase: ClimbPhase::Two,
                ..
            })
        )
    });
    let replanned = at(&|k| matches!(k, EventKind::Plan(PlanEvent::GoalReplanned { .. })));
    let waited = at(&|k| matches!(k, EventKind::Plan(PlanEvent::MoveWaiting { .. })));
    let gone = at(&|k| matches!(k, EventKind::Sim(SimEvent::ObstacleDespawned { .. })));
    let objectives = at(&|k| matches!(k, EventKind::Plan(PlanEvent::Objective { .. })));
    assert_eq!(two.len(), 1, "{two:?}");
    // At once: within 0.1 s of phase 2 (replan_after is 3 s).
    assert_eq!(replanned.len(), 1, "{replanned:?}");
    assert!(replanned[0] - two[0] < 0.1, "{two:?} {replanned:?}");
    // It waited while the ball was there, and planned the move again after it left.
    assert!(
        !waited.is_empty() && waited.iter().all(|&t| t < gone[0]),
        "{waited:?}"
    );
    assert_eq!(objectives.len(), 2, "{objectives:?}");
    assert!(objectives[1] >= gone[0], "{objectives:?} {gone:?}");
    assert!(r.verdict.passed(), "{:?}", r.verdict);
}

/// Issue #15, cup strikes: the second grade's bend took the free cup down onto the floor
/// (seeds 5 and 67 of the generalisation sweep, a still capsule and a still cylinder by
/// the coxa; 5 and 0 mm/s) because its surface check used the objective's body pose and
/// the commanded joints, and the cup as sensed sat nearer the floor than that. Now the
/// shortfall counts against the bend, and the free cup meets no surface but the wall,
/// where it attaches.
#[test]
fn the_bend_keeps_the_free_cup_off_the_floor() {
    use trilimb::run::EventKind;
    use trilimb::sim::{SimEvent, Struck};
    let base = sweep();
    let m = trilimb::model::RobotModel::load(&base.model_path).unwrap();
    for seed in [5, 67] {
        // `run` draws the seed's `[randomize]` values itself, as the sweep does.
        let r = common::run_seeds(&m, &base, &[seed]).remove(0);
        let floor = common::event_times(
            &r,
            |k| matches!(k, EventKind::Sim(SimEvent::CupStruck { what: Struck::Surface(s), .. }) if s != "wall"),
        );
        assert!(
            floor.is_empty(),
            "seed {seed}: the free cup struck the floor at {floor:?} s"
        );
        assert!(r.verdict.passed(), "seed {seed}");
    }
}

/// Issue #15, "no clear way on": an obstacle that held the limb bent far from its path
/// (seed 48 of the generalisation sweep, a still ball across the knee's path: the hip
/// pitch bent by a whole radian) left no hand-back, because every fade of the bend along
/// the path ahead took the cup through the floor; the run waited out its 20 s. Now the
/// limb un-bends in place, one joint after another if need be, back onto the path the
/// first grade checked, and the climb ends on the wall.
#[test]
fn a_large_bend_is_taken_back_in_place_when_no_fade_ahead_is_clear() {
    use trilimb::plan::{ClimbPhase, PlanEvent};
    use trilimb::run::EventKind;
    use trilimb::sim::{SimEvent, Struck};
    // The goal re-plan off, as when this failed: with it, this ball blocks the approach
    // and the goal is re-planned instead.
    let base = sweep_with_max_replans(0);
    let m = trilimb::model::RobotModel::load(&base.model_path).unwrap();
    let seed = 48;
    // `run` draws the seed's `[randomize]` values itself, as the sweep does.
    let r = common::run_seeds(&m, &base, &[seed]).remove(0);
    let three = common::event_times(&r, |k| {
        matches!(
            k,
            EventKind::Plan(PlanEvent::SwingPhase {
                phase: ClimbPhase::Three,
                ..
            })
        )
    });
    let floor = common::event_times(
        &r,
        |k| matches!(k, EventKind::Sim(SimEvent::CupStruck { what: Struck::Surface(s), .. }) if s != "wall"),
    );
    assert_eq!(three.len(), 1, "phase 3 at {three:?}");
    assert!(
        floor.is_empty(),
        "the free cup struck the floor at {floor:?} s"
    );
    assert!(r.verdict.passed(), "{:?}", r.verdict.criteria);
}

/// The un-bend spline starts where the limb is commanded (the path at `s` plus the bend),
/// reaches the unbent path at `s` with each joint in turn, and then runs through the
/// original knots after `s`; the approach knot it reports is the original one.
#[test]
fn the_unbend_spline_goes_back_to_the_path_then_along_it() {
    use trilimb::plan::spline::CubicSpline;
    use trilimb::plan::two_grade::motion::{unbend_spline, UNBEND_ORDERS};
    use trilimb::plan::two_grade::TwoGradeParams;
    let p = TwoGradeParams::default();
    let knots: Vec<Vec<f64>> = (0..5)
        .map(|i| vec![0.1 * i as f64, 0.5 - 0.05 * i as f64, -1.0 + 0.1 * i as f64])
        .collect();
    let spline = CubicSpline::paced(&knots, p.exec_speed, 0.2);
    let s = 0.5 * (spline.times()[1] + spline.times()[2]);
    let offset = [-0.3, -0.6, 0.2];
    let here = spline.at(s);
    for order in &UNBEND_ORDERS {
        let (u, approach) = unbend_spline(&p, &spline, &offset, s, order, 3);
        let start = u.at(0.0);
        for k in 0..3 {
            assert!((start[k] - (here[k] + offset[k])).abs() < 1e-9, "{order:?}");
        }
        let n = p.resume_knots;
        let faded = &u.knots()[n * order.len()];
        for k in 0..3 {
            assert!((faded[k] - here[k]).abs() < 1e-9, "{order:?}: {faded:?}");
        }
        // After the fade: knots 2, 3, 4 of the original, the approach knot (3) second.
        assert_eq!(&u.knots()[n * order.len() + 1..], &knots[2..]);
        assert_eq!(&u.knots()[approach], &knots[3]);
        // One joint at a time: when the first has faded, the others keep their bend.
        if order.len() == 3 {
            let first = &u.knots()[n];
            for k in 0..3 {
                let want = if k == order[0][0] {
                    here[k]
                } else {
                    here[k] + offset[k]
                };
                assert!((first[k] - want).abs() < 1e-9, "{order:?} joint {k}");
            }
        }
    }
}

/// `end_after_fail`: a run whose task has failed ends that long after, judged as a fail
/// with the same task failure as the run that goes its whole duration (seed 15 of the
/// generalisation sweep: a capsule appears on the coxa and both holding cups are torn
/// off at 7.41 s).
#[test]
fn a_failed_run_ends_end_after_fail_after_the_failure() {
    let base = sweep();
    let m = trilimb::model::RobotModel::load(&base.model_path).unwrap();
    let seed = 15;
    let mut whole = base.clone();
    whole.end_after_fail = None;
    let mut early = whole.clone();
    early.end_after_fail = Some(2.0);
    let rs: Vec<_> = [&whole, &early]
        .iter()
        .map(|sc| common::run_seeds(&m, sc, &[seed]).remove(0))
        .collect();
    let (w, e) = (&rs[0], &rs[1]);
    assert!(!w.verdict.passed() && !e.verdict.passed());
    assert!(
        (w.metrics.sim_time - whole.duration).abs() < 0.02,
        "{}",
        w.metrics.sim_time
    );
    let failure = w.metrics.task_failure.clone().expect("the task failed");
    assert_eq!(e.metrics.task_failure.as_ref(), Some(&failure));
    let failed_at = e
        .events
        .iter()
        .find(|ev| {
            matches!(
                &ev.kind,
                trilimb::run::EventKind::Sim(trilimb::sim::SimEvent::CupLost { .. })
            )
        })
        .map(|ev| ev.time)
        .expect("a cup was lost");
    assert!(
        (e.metrics.sim_time - (failed_at + 2.0)).abs() < 0.05,
        "ended at {} s, the cup was lost at {failed_at} s",
        e.metrics.sim_time
    );
    // What the early run found failed, the whole run found failed too.
    let failed = |r: &trilimb::run::RunResult| {
        r.verdict
            .criteria
            .iter()
            .filter(|c| !c.passed)
            .map(|c| c.name.clone())
            .collect::<Vec<_>>()
    };
    for c in failed(e) {
        assert!(failed(w).contains(&c), "{c}");
    }
}

/// `cup_strikes.lift_off`: after the goal re-plan's re-grip, the cup let go of the floor
/// and settled back onto the spot it left 16 ms later at 22 mm/s with no impulse (seed 1
/// of the generalisation sweep with `max_replans = 1`); the criterion counted that as a
/// strike away from the target. Now a touch within `near` of where the cup was held, at
/// most `lift_off` after it let go, is allowed; with `lift_off = 0` the same run fails.
#[test]
fn a_cup_settling_back_onto_the_spot_it_left_is_not_a_strike() {
    use trilimb::run::EventKind;
    use trilimb::sim::SimEvent;
    let base = sweep_with_max_replans(1);
    let m = trilimb::model::RobotModel::load(&base.model_path).unwrap();
    let seed = 1;
    let sc = base.clone();
    let mut strict = sc.clone();
    strict.criteria.cup_strikes.as_mut().unwrap().lift_off = 0.0;
    let rs: Vec<_> = [&sc, &strict]
        .iter()
        .map(|s| common::run_seeds(&m, s, &[seed]).remove(0))
        .collect();
    let r = &rs[0];
    // The re-grip on the floor, its release, and the touch right after at the same spot.
    let kinds: Vec<_> = r.events.iter().map(|e| (e.time, &e.kind)).collect();
    let regrip = kinds
        .iter()
        .filter_map(|(t, k)| match k {
            EventKind::Sim(SimEvent::CupAttached { limb, surface, at })
                if limb == "a" && surface == "floor" =>
            {
                Some((*t, *at))
            }
            _ => None,
        })
        .next()
        .expect("cup a gripped the floor again");
    let released = kinds
        .iter()
        .find(|(t, k)| {
            *t > regrip.0
                && matches!(k, EventKind::Sim(SimEvent::CupReleased { limb }) if limb == "a")
        })
        .map(|(t, _)| *t)
        .expect("and let go");
    let settled = kinds.iter().any(|(t, k)| {
        matches!(k, EventKind::Sim(SimEvent::CupStruck { limb, at, .. })
            if limb == "a" && *t >= released && *t - released <= 0.5 && (at - regrip.1).norm() <= 0.01)
    });
    assert!(settled, "no touch at the foothold after the release");
    let strikes = |r: &trilimb::run::RunResult| {
        r.verdict
            .criteria
            .iter()
            .find(|c| c.name == "cup_strikes")
            .unwrap()
            .passed
    };
    assert!(strikes(r), "{:?}", r.verdict.criteria);
    assert!(r.verdict.passed(), "{:?}", r.verdict.criteria);
    assert!(!strikes(&rs[1]), "with lift_off = 0 the touch is a strike");
}
