//! The checks of a scenario's values: each error names the file, the key and its line.

use super::*;

pub(super) use crate::error::num::short as num;

/// Checks of a scenario's values, each error naming the file, the key and its line.
pub struct Validator<'a> {
    path: &'a Path,
    text: &'a str,
}

impl<'a> Validator<'a> {
    /// The checks of `text`, read from `path`.
    pub fn new(path: &'a Path, text: &'a str) -> Validator<'a> {
        Validator { path, text }
    }
}

impl Validator<'_> {
    /// Bad input at `key`, with the line of the key when it can be found.
    pub fn bad(&self, key: &str, problem: impl Into<String>) -> crate::error::Error {
        let loc = match locate(self.text, key) {
            Some(l) => format!("line {l}: {key}"),
            None => key.to_string(),
        };
        BadInput::new(self.path, loc, problem).into()
    }

    pub fn finite(&self, key: &str, v: f64) -> Result<()> {
        if !v.is_finite() {
            return Err(self.bad(key, format!("must be a finite number, got {}", num(v))));
        }
        Ok(())
    }

    pub fn positive(&self, key: &str, v: f64) -> Result<()> {
        self.finite(key, v)?;
        if v <= 0.0 {
            return Err(self.bad(key, format!("must be > 0, got {}", num(v))));
        }
        Ok(())
    }

    pub fn non_negative(&self, key: &str, v: f64) -> Result<()> {
        self.finite(key, v)?;
        if v < 0.0 {
            return Err(self.bad(key, format!("must be >= 0, got {}", num(v))));
        }
        Ok(())
    }

    /// A finite number in `[lo, hi]`.
    pub fn within(&self, key: &str, v: f64, lo: f64, hi: f64) -> Result<()> {
        self.finite(key, v)?;
        if v < lo || v > hi {
            return Err(self.bad(
                key,
                format!("must be in [{}, {}], got {}", num(lo), num(hi), num(v)),
            ));
        }
        Ok(())
    }

    /// A count in `1..=max` (every count has an upper bound: a count is memory and time).
    pub fn count(&self, key: &str, v: usize, max: usize) -> Result<()> {
        if v == 0 || v > max {
            return Err(self.bad(key, format!("must be in 1..={max}, got {v}")));
        }
        Ok(())
    }

    /// A list of at most `max` entries.
    pub fn list(&self, key: &str, len: usize, max: usize) -> Result<()> {
        if len > max {
            return Err(self.bad(key, format!("has {len} entries, at most {max} allowed")));
        }
        Ok(())
    }

    pub(super) fn limb(&self, key: &str, name: &str) -> Result<()> {
        if !["a", "b", "c"].contains(&name) {
            return Err(self.bad(key, format!("'{name}' is not a limb (a, b or c)")));
        }
        Ok(())
    }

    /// The climb task (every climb planner uses it).
    pub(super) fn climb(&self, f: &ScenarioFile) -> Result<()> {
        let c =
            f.task.climb.as_ref().ok_or_else(|| {
                self.bad("task.climb", "the two-grade planner needs a climb task")
            })?;
        if c.moves.is_empty() {
            return Err(self.bad("task.climb.move", "has no move"));
        }
        self.list("task.climb.move", c.moves.len(), limits::LIST)?;
        for (i, m) in c.moves.iter().enumerate() {
            self.limb(&format!("task.climb.move[{i}].limb"), &m.limb)?;
            for (k, v) in m.target.iter().enumerate() {
                self.finite(&format!("task.climb.move[{i}].target[{k}]"), *v)?;
            }
        }
        Ok(())
    }

    pub(super) fn check(&self, f: &ScenarioFile) -> Result<()> {
        if f.name.trim().is_empty() {
            return Err(self.bad("name", "must not be empty"));
        }
        if !f
            .name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        {
            return Err(self.bad(
                "name",
                "may hold only letters, digits, '_' and '-' (it names the log file)",
            ));
        }
        if f.name.len() > 100 {
            return Err(self.bad("name", "is longer than 100 characters"));
        }
        self.positive("duration", f.duration)?;
        if f.duration > limits::DURATION {
            return Err(self.bad(
                "duration",
                format!(
                    "{} s is longer than the {} s a run may last",
                    f.duration,
                    limits::DURATION
                ),
            ));
        }
        if let Some(h) = f.end_after_done {
            self.within("end_after_done", h, 0.0, f.duration)?;
        }
        if let Some(h) = f.end_after_fail {
            self.within("end_after_fail", h, 0.0, f.duration)?;
        }
        for (i, g) in f.world.gravity.iter().enumerate() {
            self.finite(&format!("world.gravity[{i}]"), *g)?;
        }
        let g = f.world.gravity.iter().map(|g| g * g).sum::<f64>().sqrt();
        if g == 0.0 || g > limits::GRAVITY {
            return Err(self.bad(
                "world.gravity",
                format!(
                    "its magnitude {} m/s² must be above 0 and at most {} m/s²",
                    num(g),
                    limits::GRAVITY
                ),
            ));
        }
        self.within(
            "world.floor_friction",
            f.world.floor_friction,
            0.0,
            limits::FRICTION,
        )?;
        if let Some(w) = &f.world.wall {
            for (k, v) in [("x", w.x), ("height", w.height), ("width", w.width)] {
                self.positive(&format!("world.wall.{k}"), v)?;
                self.within(&format!("world.wall.{k}"), v, 0.0, limits::DISTANCE)?;
            }
            self.within("world.wall.friction", w.friction, 0.0, limits::FRICTION)?;
        }
        for (i, v) in f.robot.base_xy.iter().enumerate() {
            let d = limits::DISTANCE;
            self.within(&format!("robot.base_xy[{i}]"), *v, -d, d)?;
        }
        self.finite("robot.base_yaw_deg", f.robot.base_yaw_deg)?;
        self.finite("robot.stance_hip_pitch_deg", f.robot.stance_hip_pitch_deg)?;
        self.finite("robot.stance_knee_deg", f.robot.stance_knee_deg)?;
        for (i, v) in f.robot.stance_hip_yaw_deg.iter().enumerate() {
            self.finite(&format!("robot.stance_hip_yaw_deg[{i}]"), *v)?;
        }
        if let Some(a) = &f.robot.attached {
            for (i, l) in a.iter().enumerate() {
                self.limb(&format!("robot.attached[{i}]"), l)?;
            }
            if let Some((i, l)) = a.iter().enumerate().find(|(i, l)| a[..*i].contains(l)) {
                return Err(self.bad(
                    &format!("robot.attached[{i}]"),
                    format!("'{l}' is listed twice"),
                ));
            }
            if a.len() < 2 {
                return Err(self.bad("robot.attached", "at least two cups must hold at the start"));
            }
        }
        self.positive("sim.dt", f.sim.dt)?;
        if f.sim.dt < limits::MIN_DT {
            return Err(self.bad(
                "sim.dt",
                format!(
                    "{} s is finer than the {} s allowed",
                    f.sim.dt,
                    limits::MIN_DT
                ),
            ));
        }
        if f.sim.dt > 0.01 {
            return Err(self.bad(
                "sim.dt",
                format!(
                    "{} s is too coarse for this robot (at most 0.01 s)",
                    f.sim.dt
                ),
            ));
        }
        self.positive("sim.control_rate", f.sim.control_rate)?;
        if f.sim.control_rate < limits::MIN_CONTROL_RATE {
            return Err(self.bad(
                "sim.control_rate",
                format!(
                    "{} Hz is below the {} Hz allowed (the planner and the servos act only at control ticks)",
                    num(f.sim.control_rate),
                    limits::MIN_CONTROL_RATE
                ),
            ));
        }
        let ratio = 1.0 / (f.sim.dt * f.sim.control_rate);
        if ratio < 1.0 - 1e-9 || (ratio - ratio.round()).abs() > 1e-6 {
            return Err(self.bad("sim.control_rate", format!("the control period must be a whole number of physics steps (dt {} s, rate {} Hz)", f.sim.dt, f.sim.control_rate)));
        }
        if f.sim.solver_iterations == 0 || f.sim.solver_iterations > 64 {
            return Err(self.bad(
                "sim.solver_iterations",
                format!("must be 1..=64, got {}", f.sim.solver_iterations),
            ));
        }
        // The run's first control tick is at 0 s; a run shorter than one control period
        // would never see a second one.
        let period = 1.0 / f.sim.control_rate;
        if f.duration < period {
            return Err(self.bad(
                "duration",
                format!(
                    "{} s is shorter than one control period ({period} s at {} Hz)",
                    f.duration, f.sim.control_rate
                ),
            ));
        }
        self.within("perception.latency", f.perception.latency, 0.0, f.duration)?;
        self.within("planning.cpu_factor", f.planning.cpu_factor, 0.01, 1000.0)?;
        let p = &f.perception;
        self.within(
            "perception.prediction_horizon",
            p.prediction_horizon,
            0.0,
            60.0,
        )?;
        self.list(
            "perception.prediction_samples",
            p.prediction_samples,
            limits::PREDICTION_SAMPLES,
        )?;
        self.within(
            "perception.replan_distance",
            p.replan_distance,
            0.0,
            limits::SIZE,
        )?;
        self.within("task.plan_budget", f.task.plan_budget, 1e-3, 3600.0)?;
        self.within("task.drift_limit", f.task.drift_limit, 0.0, limits::SIZE)?;
        self.within(
            "task.attach_tolerance",
            f.task.attach_tolerance,
            0.0,
            limits::SIZE,
        )?;
        self.list("task.step", f.task.step.len(), limits::LIST)?;
        self.list("obstacle", f.obstacle.len(), limits::LIST)?;
        self.list("disturbance", f.disturbance.len(), limits::LIST)?;
        for (i, d) in f.disturbance.iter().enumerate() {
            let k = format!("disturbance[{i}]");
            if d.link.trim().is_empty() {
                return Err(self.bad(&format!("{k}.link"), "names no link"));
            }
            self.within(&format!("{k}.start"), d.start, 0.0, f.duration)?;
            self.within(&format!("{k}.duration"), d.duration, f.sim.dt, f.duration)?;
            for (j, v) in d.force.iter().enumerate() {
                self.within(
                    &format!("{k}.force[{j}]"),
                    *v,
                    -limits::FORCE,
                    limits::FORCE,
                )?;
            }
            for (j, v) in d.torque.iter().enumerate() {
                self.within(
                    &format!("{k}.torque[{j}]"),
                    *v,
                    -limits::FORCE,
                    limits::FORCE,
                )?;
            }
        }
        if let Some(e) = &f.task.external {
            if e.command.trim().is_empty() {
                return Err(self.bad("task.external.command", "is empty"));
            }
            self.positive("task.external.budget", e.budget)?;
            self.within(
                "task.external.budget",
                e.budget,
                0.0,
                super::external::MAX_BUDGET,
            )?;
        }
        match f.task.planner.as_str() {
            "script" => {
                if f.task.step.is_empty() {
                    return Err(self.bad("task", "has no step"));
                }
            }
            "progressive_ga" | "vsga" | "rrt_connect" => {
                if f.task.reach.is_none() && f.task.climb.is_some() {
                    self.climb(f)?;
                } else if f.task.reach.is_none() {
                    return Err(self.bad(
                        "task.reach",
                        "the GA and RRT-Connect planners need a reach task or a climb task",
                    ));
                }
            }
            "two_grade" => {
                self.climb(f)?;
                if f.task.compliance.is_none() {
                    return Err(self.bad(
                        "task.compliance",
                        "the two-grade planner needs [task.compliance] rules = \"<file>\"",
                    ));
                }
            }
            "external" => {
                if f.task.external.is_none() {
                    return Err(self.bad(
                        "task.external",
                        "planner = \"external\" needs [task.external] command = \"<program>\"",
                    ));
                }
                if f.task.climb.is_some() {
                    self.climb(f)?;
                }
            }
            // A planner a binary registered: the planner registry (`plan::config`) knows
            // the names, and refuses one it does not have with the file and the key.
            _ => {
                if f.task.climb.is_some() {
                    self.climb(f)?;
                }
            }
        }
        if let Some(r) = &f.task.reach {
            self.limb("task.reach.limb", &r.limb)?;
            for (i, v) in r.target.iter().enumerate() {
                self.finite(&format!("task.reach.target[{i}]"), *v)?;
            }
            self.positive("task.reach.tolerance", r.tolerance)?;
            self.within("task.reach.tolerance", r.tolerance, 0.0, limits::SIZE)?;
            self.finite("task.reach.balance_margin", r.balance_margin)?;
        }
        // A step's duration or timeout: at least one control period, at most a run.
        let step_time = |key: String, v: f64| -> Result<()> {
            self.positive(&key, v)?;
            self.within(&key, v, period, limits::DURATION)
        };
        let size = limits::SIZE;
        for (i, s) in f.task.step.iter().enumerate() {
            let k = format!("task.step[{i}]");
            match s {
                Step::Hold { duration } => step_time(format!("{k}.duration"), *duration)?,
                Step::ShiftBody {
                    duration,
                    by,
                    unload,
                    center,
                    margin,
                } => {
                    step_time(format!("{k}.duration"), *duration)?;
                    self.within(&format!("{k}.margin"), *margin, -size, size)?;
                    let n = by.is_some() as u8 + unload.is_some() as u8 + *center as u8;
                    if n != 1 {
                        return Err(self.bad(
                            &k,
                            "shift_body needs exactly one of `by`, `unload` or `center = true`",
                        ));
                    }
                    if let Some(b) = by {
                        for (j, v) in b.iter().enumerate() {
                            self.within(&format!("{k}.by[{j}]"), *v, -size, size)?;
                        }
                    }
                    if let Some(l) = unload {
                        self.limb(&format!("{k}.unload"), l)?;
                    } else if *margin != 0.0 {
                        // Ignored without `unload`: refused like any key that does not apply.
                        return Err(self.bad(
                            &format!("{k}.margin"),
                            "applies only with `unload` (the distance from the line through the other cups)",
                        ));
                    }
                }
                Step::Release { limb } => self.limb(&format!("{k}.limb"), limb)?,
                Step::Swing {
                    limb,
                    by,
                    lift,
                    duration,
                } => {
                    self.limb(&format!("{k}.limb"), limb)?;
                    step_time(format!("{k}.duration"), *duration)?;
                    self.positive(&format!("{k}.lift"), *lift)?;
                    self.within(&format!("{k}.lift"), *lift, 0.0, size)?;
                    for (j, v) in by.iter().enumerate() {
                        self.within(&format!("{k}.by[{j}]"), *v, -size, size)?;
                    }
                }
                Step::Attach { limb, timeout } => {
                    self.limb(&format!("{k}.limb"), limb)?;
                    step_time(format!("{k}.timeout"), *timeout)?;
                }
            }
        }
        self.obstacles(f)?;
        self.criteria(f)?;
        self.randomize(f)?;
        Ok(())
    }
}

/// Best-effort line of a dotted key path such as `obstacle[1].size[0]` in TOML text:
/// finds the n-th `[[obstacle]]` (or `[obstacle]`) header, then the key after it.
fn locate(text: &str, key: &str) -> Option<usize> {
    let mut start_line = 0usize;
    let parts: Vec<&str> = key.split('.').collect();
    let lines: Vec<&str> = text.lines().collect();
    let mut section = String::new();
    for (pi, part) in parts.iter().enumerate() {
        let (name, idx) = match part.find('[') {
            Some(b) => (
                &part[..b],
                part[b + 1..part.find(']')?].parse::<usize>().ok(),
            ),
            None => (*part, None),
        };
        if !section.is_empty() {
            section.push('.');
        }
        section.push_str(name);
        let last = pi + 1 == parts.len();
        if let (Some(i), false) = (idx, last) {
            // An array of tables: find its i-th header.
            let header = format!("[[{section}]]");
            let mut seen = 0;
            let mut found = None;
            for (ln, l) in lines.iter().enumerate().skip(start_line) {
                if l.trim() == header {
                    if seen == i {
                        found = Some(ln);
                        break;
                    }
                    seen += 1;
                }
            }
            start_line = found? + 1;
            section.clear();
        } else if !last {
            let header = format!("[{section}]");
            if let Some(ln) = lines
                .iter()
                .skip(start_line)
                .position(|l| l.trim() == header)
            {
                start_line += ln + 1;
                section.clear();
            }
        } else {
            for (ln, l) in lines.iter().enumerate().skip(start_line) {
                let t = l.trim_start();
                if t.starts_with(name) && t[name.len()..].trim_start().starts_with('=') {
                    return Some(ln + 1);
                }
                if ln > start_line && t.starts_with('[') && section.is_empty() {
                    break;
                }
            }
            return if start_line > 0 {
                Some(start_line)
            } else {
                None
            };
        }
    }
    None
}
