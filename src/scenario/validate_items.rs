//! The checks of a scenario's obstacles and of its `[randomize]` table (the longest two
//! parts of [`Validator`]'s check).

use super::validate::num;
use super::*;

impl Validator<'_> {
    /// Every `[[obstacle]]`: names, spawn order, shape sizes, motion.
    pub(super) fn obstacles(&self, f: &ScenarioFile) -> Result<()> {
        let mut last_spawn = f64::NEG_INFINITY;
        let mut names = std::collections::HashSet::new();
        for (i, o) in f.obstacle.iter().enumerate() {
            let k = format!("obstacle[{i}]");
            if o.name.is_empty() || !names.insert(o.name.as_str()) {
                return Err(self.bad(
                    &format!("{k}.name"),
                    format!("'{}' is empty or used twice", o.name),
                ));
            }
            self.non_negative(&format!("{k}.spawn"), o.spawn)?;
            self.non_negative(&format!("{k}.spawn_jitter"), o.spawn_jitter)?;
            if o.spawn < last_spawn {
                return Err(self.bad(&format!("{k}.spawn"), format!("{} s is earlier than the obstacle before it ({last_spawn} s): the schedule must be in time order", o.spawn)));
            }
            last_spawn = o.spawn;
            if o.spawn > f.duration {
                return Err(self.bad(
                    &format!("{k}.spawn"),
                    format!(
                        "{} s is after the end of the run ({} s)",
                        o.spawn, f.duration
                    ),
                ));
            }
            // The latest spawn a seed can draw: the jitter and [randomize]'s spawn delay
            // must keep it inside the run, or the obstacle silently never appears.
            let delay = f
                .randomize
                .as_ref()
                .and_then(|r| r.spawn_delay)
                .map_or(0.0, |[_, hi]| hi.max(0.0));
            if o.spawn + o.spawn_jitter + delay > f.duration {
                let key = if o.spawn_jitter > 0.0 || delay == 0.0 {
                    format!("{k}.spawn_jitter")
                } else {
                    "randomize.spawn_delay".to_string()
                };
                return Err(self.bad(
                    &key,
                    format!(
                        "spawn {} s + spawn_jitter {} s + the largest [randomize] spawn_delay {} s is after the end of the run ({} s): a seed could draw a spawn that never happens",
                        num(o.spawn), num(o.spawn_jitter), num(delay), f.duration
                    ),
                ));
            }
            if let Some(d) = o.despawn {
                self.within(&format!("{k}.despawn"), d, 0.0, limits::DURATION)?;
                if d <= o.spawn {
                    return Err(self.bad(
                        &format!("{k}.despawn"),
                        format!("{d} s is not after the spawn time {} s", o.spawn),
                    ));
                }
            }
            // A key the shape does not use would be silently ignored: refused.
            let unused: &[(&str, bool)] = match o.shape {
                ObstacleShape::Sphere => {
                    &[("size", o.size.is_some()), ("length", o.length.is_some())]
                }
                ObstacleShape::Capsule | ObstacleShape::Cylinder => &[("size", o.size.is_some())],
                ObstacleShape::Box => &[
                    ("radius", o.radius.is_some()),
                    ("length", o.length.is_some()),
                ],
            };
            if let Some((key, _)) = unused.iter().find(|(_, given)| *given) {
                let what = format!("{:?}", o.shape).to_lowercase();
                let uses = match o.shape {
                    ObstacleShape::Sphere => "`radius`",
                    ObstacleShape::Capsule | ObstacleShape::Cylinder => "`radius` and `length`",
                    ObstacleShape::Box => "`size`",
                };
                return Err(self.bad(
                    &format!("{k}.{key}"),
                    format!("a {what} has no `{key}` (it uses {uses})"),
                ));
            }
            match o.shape {
                ObstacleShape::Sphere => {
                    let r = o.radius.ok_or_else(|| {
                        self.bad(&format!("{k}.radius"), "a sphere needs `radius`")
                    })?;
                    self.positive(&format!("{k}.radius"), r)?;
                    self.within(&format!("{k}.radius"), r, limits::MIN_SIZE, limits::SIZE)?;
                }
                ObstacleShape::Capsule | ObstacleShape::Cylinder => {
                    let what = format!("{:?}", o.shape).to_lowercase();
                    let r = o.radius.ok_or_else(|| {
                        self.bad(&format!("{k}.radius"), format!("a {what} needs `radius`"))
                    })?;
                    self.positive(&format!("{k}.radius"), r)?;
                    self.within(&format!("{k}.radius"), r, limits::MIN_SIZE, limits::SIZE)?;
                    let l = o.length.ok_or_else(|| {
                        self.bad(&format!("{k}.length"), format!("a {what} needs `length`"))
                    })?;
                    self.positive(&format!("{k}.length"), l)?;
                    self.within(&format!("{k}.length"), l, limits::MIN_SIZE, limits::SIZE)?;
                }
                ObstacleShape::Box => {
                    let s = o
                        .size
                        .ok_or_else(|| self.bad(&format!("{k}.size"), "a box needs `size`"))?;
                    for (j, v) in s.iter().enumerate() {
                        self.positive(&format!("{k}.size[{j}]"), *v)?;
                        self.within(
                            &format!("{k}.size[{j}]"),
                            *v,
                            limits::MIN_SIZE,
                            limits::SIZE,
                        )?;
                    }
                }
            }
            if let Some(m) = o.mass {
                self.positive(&format!("{k}.mass"), m)?;
                self.within(&format!("{k}.mass"), m, 0.0, limits::MASS)?;
                if !o.path.is_empty() {
                    return Err(self.bad(
                        &format!("{k}.mass"),
                        "a dynamic obstacle (with `mass`) moves by physics: it takes no `path`",
                    ));
                }
            }
            if let Some(v) = o.velocity {
                if o.mass.is_none() {
                    return Err(self.bad(
                        &format!("{k}.velocity"),
                        "only a dynamic obstacle (with `mass`) has a starting `velocity`",
                    ));
                }
                for (j, x) in v.iter().enumerate() {
                    self.within(
                        &format!("{k}.velocity[{j}]"),
                        *x,
                        -limits::SPEED,
                        limits::SPEED,
                    )?;
                }
            }
            let d = limits::DISTANCE;
            for (j, v) in o.xyz.iter().enumerate() {
                self.within(&format!("{k}.xyz[{j}]"), *v, -d, d)?;
            }
            for (j, v) in o.rpy_deg.iter().enumerate() {
                self.finite(&format!("{k}.rpy_deg[{j}]"), *v)?;
            }
            self.within(&format!("{k}.friction"), o.friction, 0.0, limits::FRICTION)?;
            self.list(&format!("{k}.path"), o.path.len(), limits::LIST)?;
            let mut last_t = f64::NEG_INFINITY;
            for (j, w) in o.path.iter().enumerate() {
                let wk = format!("{k}.path[{j}].t");
                self.within(&wk, w.t, 0.0, limits::DURATION)?;
                if w.t <= last_t {
                    return Err(self.bad(
                        &wk,
                        format!("{} s is not after the waypoint before it ({last_t} s)", w.t),
                    ));
                }
                last_t = w.t;
                for (m, v) in w.xyz.iter().enumerate() {
                    self.within(&format!("{k}.path[{j}].xyz[{m}]"), *v, -d, d)?;
                }
            }
        }
        Ok(())
    }

    /// `[randomize]`: each range within bounds and in order, and what each key needs.
    pub(super) fn randomize(&self, f: &ScenarioFile) -> Result<()> {
        if let Some(r) = &f.randomize {
            // Each range within bounds, so that a draw is a sane number (and `hi - lo`
            // cannot overflow to infinity).
            for (k, v, lo, max) in [
                ("obstacle_scale", r.obstacle_scale, Some(0.0), limits::SCALE),
                ("spawn_delay", r.spawn_delay, Some(0.0), f.duration),
                ("position_offset", r.position_offset, None, limits::DISTANCE),
                ("velocity", r.velocity, None, limits::SPEED),
                (
                    "perception_latency",
                    r.perception_latency,
                    Some(0.0),
                    f.duration,
                ),
                (
                    "cup_limit_scale",
                    r.cup_limit_scale,
                    Some(0.0),
                    limits::SCALE,
                ),
                (
                    "drive_torque_scale",
                    r.drive_torque_scale,
                    Some(0.0),
                    limits::SCALE,
                ),
                ("friction", r.friction, Some(0.0), limits::FRICTION),
                ("wall_offset", r.wall_offset, None, limits::DISTANCE),
            ] {
                if let Some([a, b]) = v {
                    let key = format!("randomize.{k}");
                    self.within(&key, a, -max, max)?;
                    self.within(&key, b, -max, max)?;
                    if b < a {
                        return Err(self.bad(&key, format!("range [{a}, {b}] is reversed")));
                    }
                    if lo.is_some_and(|lo| a < lo || (a == lo && k.ends_with("scale"))) {
                        return Err(self.bad(&key, format!("range [{a}, {b}] must be above 0")));
                    }
                    if k.ends_with("scale") && a < limits::MIN_SCALE {
                        return Err(self.bad(
                            &key,
                            format!(
                                "range [{a}, {b}]: a factor must be at least {}",
                                limits::MIN_SCALE
                            ),
                        ));
                    }
                }
            }
            if let Some(p) = r.moving {
                self.within("randomize.moving", p, 0.0, 1.0)?;
                if r.velocity.is_none() {
                    return Err(self.bad(
                        "randomize.moving",
                        "is the probability of moving at the drawn velocity: give randomize.velocity too",
                    ));
                }
            }
            if r.wall_offset.is_some() && f.world.wall.is_none() {
                return Err(self.bad("randomize.wall_offset", "the scenario has no [world.wall]"));
            }
            if let Some(l) = &r.obstacle_shape {
                if l.is_empty() {
                    return Err(self.bad("randomize.obstacle_shape", "the list is empty"));
                }
                self.list("randomize.obstacle_shape", l.len(), limits::LIST)?;
            }
        }
        Ok(())
    }
}
