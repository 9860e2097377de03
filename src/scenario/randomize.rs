//! `[randomize]`: what a seed draws and the scenario it runs (obstacle jitter, then each
//! item in a fixed order of a ChaCha8 stream of the seed, new keys after the older ones).

use super::*;

/// Domain randomisation (`[randomize]`): each run draws, with its seed, one value per
/// item from these uniform ranges ([low, high]), so a sweep's runs differ and any run is
/// reproduced by `trilimb run SCENARIO --seed S`. Applied by [`Scenario::for_seed`] and
/// [`Scenario::model_for_seed`].
#[derive(Debug, Clone, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RandomizeSpec {
    /// Every obstacle's shape is drawn from this list (a sphere's radius r becomes a
    /// 2r cube or an r-radius capsule of length 2r, and back).
    pub obstacle_shape: Option<Vec<ObstacleShape>>,
    /// Factor on every obstacle's size (radius, size, length).
    #[serde(default, deserialize_with = "fixed::option")]
    pub obstacle_scale: Option<[f64; 2]>,
    /// s added to every obstacle's spawn (and despawn).
    #[serde(default, deserialize_with = "fixed::option")]
    pub spawn_delay: Option<[f64; 2]>,
    /// m added to each coordinate of every obstacle's spawn position (drawn per axis).
    #[serde(default, deserialize_with = "fixed::option")]
    pub position_offset: Option<[f64; 2]>,
    /// m/s: each velocity component (drawn per axis, the same for every obstacle). A
    /// static obstacle then moves in a straight line from its spawn until the end of the
    /// run; a dynamic one (with `mass`) starts with its own `velocity` plus the draw; one
    /// with a `path` keeps its path.
    #[serde(default, deserialize_with = "fixed::option")]
    pub velocity: Option<[f64; 2]>,
    /// s
    #[serde(default, deserialize_with = "fixed::option")]
    pub perception_latency: Option<[f64; 2]>,
    /// Factor on the cups' pull-off, shear and peel limits.
    #[serde(default, deserialize_with = "fixed::option")]
    pub cup_limit_scale: Option<[f64; 2]>,
    /// Factor on the worm joints' drive torque.
    #[serde(default, deserialize_with = "fixed::option")]
    pub drive_torque_scale: Option<[f64; 2]>,
    /// Friction coefficient of the floor, the wall and every obstacle.
    #[serde(default, deserialize_with = "fixed::option")]
    pub friction: Option<[f64; 2]>,
    /// Probability (0 to 1) that a run's static obstacles move at the drawn `velocity`
    /// (absent: they always do when `velocity` is given). Lets one sweep mix still and
    /// moving obstacles.
    pub moving: Option<f64>,
    /// m added to the wall's x, with every climb target on the wall and every `cup_on`
    /// target on the wall (the wall nearer or farther from the robot).
    #[serde(default, deserialize_with = "fixed::option")]
    pub wall_offset: Option<[f64; 2]>,
}

/// The values one run drew from `[randomize]` (absent: not randomised).
#[derive(Debug, Clone, Default, serde::Serialize, PartialEq)]
pub struct Drawn {
    pub obstacle_shape: Vec<String>,
    pub obstacle_scale: Option<f64>,
    pub spawn_delay: Option<f64>,
    pub position_offset: Option<[f64; 3]>,
    pub velocity: Option<[f64; 3]>,
    pub perception_latency: Option<f64>,
    pub cup_limit_scale: Option<f64>,
    pub drive_torque_scale: Option<f64>,
    pub friction: Option<f64>,
    /// Whether the obstacles moved (only with `[randomize] moving`).
    pub moving: Option<bool>,
    pub wall_offset: Option<f64>,
}

impl Scenario {
    /// The scenario as run with `seed`: every obstacle's `spawn_jitter` drawn, then every
    /// `[randomize]` item (a ChaCha8 stream of the seed, in a fixed order), so a scenario
    /// and a seed always give the same run.
    pub fn for_seed(&self, seed: u64) -> Scenario {
        self.draw(seed).0
    }

    /// The values `seed` draws from `[randomize]`.
    pub fn drawn(&self, seed: u64) -> Drawn {
        self.draw(seed).1
    }

    /// The model as run with `seed`: `[randomize]`'s cup-limit and drive-torque factors.
    pub fn model_for_seed(
        &self,
        model: &crate::model::RobotModel,
        seed: u64,
    ) -> crate::model::RobotModel {
        let d = self.drawn(seed);
        let mut m = model.clone();
        if let Some(k) = d.cup_limit_scale {
            m.cup.pull_off *= k;
            m.cup.shear *= k;
            m.cup.peel *= k;
        }
        if let Some(k) = d.drive_torque_scale {
            m.worm.drive_torque *= k;
        }
        m
    }

    fn draw(&self, seed: u64) -> (Scenario, Drawn) {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x6f62_7374_6163_6c65);
        let mut sc = self.clone();
        for o in sc.obstacles.iter_mut() {
            let d = if o.spawn_jitter > 0.0 {
                rng.random_range(0.0..o.spawn_jitter)
            } else {
                0.0
            };
            o.spawn += d;
            if let Some(t) = o.despawn.as_mut() {
                *t += d;
            }
            o.spawn_jitter = 0.0;
        }
        let mut d = Drawn::default();
        let Some(r) = self.randomize.clone() else {
            return (sc, d);
        };
        let mut u = |range: Option<[f64; 2]>| -> Option<f64> {
            range.map(|[lo, hi]| {
                if hi > lo {
                    rng.random_range(lo..=hi)
                } else {
                    lo
                }
            })
        };
        d.obstacle_scale = u(r.obstacle_scale);
        d.spawn_delay = u(r.spawn_delay);
        d.position_offset = r
            .position_offset
            .map(|_| [0, 1, 2].map(|_| u(r.position_offset).unwrap_or(0.0)));
        d.velocity = r
            .velocity
            .map(|_| [0, 1, 2].map(|_| u(r.velocity).unwrap_or(0.0)));
        d.perception_latency = u(r.perception_latency);
        d.cup_limit_scale = u(r.cup_limit_scale);
        d.drive_torque_scale = u(r.drive_torque_scale);
        d.friction = u(r.friction);
        let shapes: Vec<Option<ObstacleShape>> = sc
            .obstacles
            .iter()
            .map(|_| {
                r.obstacle_shape
                    .as_ref()
                    .filter(|l| !l.is_empty())
                    .map(|l| l[rng.random_range(0..l.len())])
            })
            .collect();
        // Drawn after every older item, so that adding these keys left the other draws
        // of a seed as they were.
        d.moving = r.moving.map(|p| rng.random_bool(p.clamp(0.0, 1.0)));
        if d.moving == Some(false) {
            d.velocity = None;
        }
        d.wall_offset = r.wall_offset.map(|[lo, hi]| {
            if hi > lo {
                rng.random_range(lo..=hi)
            } else {
                lo
            }
        });
        if let (Some(off), Some(w)) = (d.wall_offset, sc.world.wall.as_mut()) {
            let x0 = w.x;
            w.x += off;
            // What was on the wall stays on it.
            let on_wall = |x: f64| (x - x0).abs() < 1e-9;
            if let Some(c) = sc.task.climb.as_mut() {
                for m in c.moves.iter_mut().filter(|m| on_wall(m.target[0])) {
                    m.target[0] += off;
                }
            }
            if let Some(l) = sc.criteria.cup_on.as_mut() {
                for c in l.iter_mut().filter(|c| c.surface == "wall") {
                    c.target[0] += off;
                }
            }
        }
        for (o, shape) in sc.obstacles.iter_mut().zip(shapes) {
            if let Some(shape) = shape {
                let r0 = o
                    .radius
                    .or(o.size.map(|s| s[0].min(s[1]).min(s[2]) / 2.0))
                    .unwrap_or(0.02);
                match shape {
                    ObstacleShape::Sphere => {
                        o.radius = Some(r0);
                        o.size = None;
                        o.length = None;
                    }
                    ObstacleShape::Box => {
                        o.size = Some([2.0 * r0; 3]);
                        o.radius = None;
                        o.length = None;
                    }
                    ObstacleShape::Capsule | ObstacleShape::Cylinder => {
                        o.radius = Some(r0);
                        o.length = Some(2.0 * r0);
                        o.size = None;
                    }
                }
                o.shape = shape;
                d.obstacle_shape.push(format!("{shape:?}").to_lowercase());
            }
            if let Some(k) = d.obstacle_scale {
                o.radius = o.radius.map(|x| x * k);
                o.length = o.length.map(|x| x * k);
                o.size = o.size.map(|s| s.map(|x| x * k));
            }
            if let Some(dt) = d.spawn_delay {
                o.spawn += dt;
                if let Some(t) = o.despawn.as_mut() {
                    *t += dt;
                }
            }
            if let Some(off) = d.position_offset {
                let shift = |p: &mut [f64; 3]| {
                    for (x, dx) in p.iter_mut().zip(off) {
                        *x += dx;
                    }
                };
                shift(&mut o.xyz);
                for w in o.path.iter_mut() {
                    shift(&mut w.xyz);
                }
            }
            if let (Some(v), Some(_)) = (d.velocity, o.mass) {
                // A dynamic obstacle moves by physics: the draw is added to the velocity
                // it starts with (its own `velocity`, zero without one).
                let v0 = o.velocity.unwrap_or([0.0; 3]);
                o.velocity = Some([v0[0] + v[0], v0[1] + v[1], v0[2] + v[2]]);
            } else if let (Some(v), true) = (d.velocity, o.path.is_empty()) {
                let t = (sc.duration - o.spawn).max(1e-3);
                o.path = vec![
                    Waypoint { t: 0.0, xyz: o.xyz },
                    Waypoint {
                        t,
                        xyz: [
                            o.xyz[0] + v[0] * t,
                            o.xyz[1] + v[1] * t,
                            o.xyz[2] + v[2] * t,
                        ],
                    },
                ];
            }
            if let Some(f) = d.friction {
                o.friction = f;
            }
        }
        if let Some(l) = d.perception_latency {
            sc.perception.latency = l;
        }
        if let Some(f) = d.friction {
            sc.world.floor_friction = f;
            if let Some(w) = sc.world.wall.as_mut() {
                w.friction = f;
            }
        }
        (sc, d)
    }
}
