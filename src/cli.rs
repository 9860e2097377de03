//! The command implementations behind `main`: they print and return an exit code.

use crate::model::RobotModel;
use crate::record::{inspect::inspect as inspect_log, Recorder};
use crate::run::{run_observed, NoObserver, RunObserver, RunOptions};
use crate::scenario::Scenario;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};

/// Exit code of a bad-input error.
pub const EXIT_BAD_INPUT: u8 = 2;

/// Where a recording goes by default: `logs/<scenario>-s<seed>.mcap`.
pub fn default_log_path(scenario: &str, seed: u64) -> PathBuf {
    PathBuf::from("logs").join(format!("{scenario}-s{seed}.mcap"))
}

/// The process-wide stop flag, raised by SIGINT or SIGTERM.
pub fn stop_flag() -> Arc<AtomicBool> {
    static FLAG: OnceLock<Arc<AtomicBool>> = OnceLock::new();
    FLAG.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        let f = flag.clone();
        // If a handler cannot be installed the run still works; it just cannot be stopped
        // gracefully.
        let _ = ctrlc::set_handler(move || f.store(true, Ordering::SeqCst));
        flag
    })
    .clone()
}

/// Options of `trilimb run`.
pub struct RunArgs {
    pub scenario: PathBuf,
    pub seed: Option<u64>,
    pub progress: bool,
    pub out: Option<PathBuf>,
    pub record: bool,
    pub command_line: String,
    /// s of wall time before the run is stopped with the verdict `timeout`.
    pub max_wall: f64,
    /// Run with this planner instead of the scenario's.
    pub planner: Option<String>,
    /// Serve the run live on HOST:PORT (`--live`), paced at `rate`.
    pub live: Option<String>,
    pub rate: f64,
}

/// `--planner P`: runs the scenario's task with planner `P` instead of its own. Err: the
/// exit code for a planner that cannot do the task (the message is printed).
fn override_planner(sc: &mut Scenario, p: &str, scenario: &Path) -> Result<(), u8> {
    let ok = match p {
        "progressive_ga" | "vsga" | "rrt_connect" => {
            sc.task.reach.is_some() || sc.task.climb.is_some()
        }
        "two_grade" => sc.task.climb.is_some(),
        "script" => !sc.task.step.is_empty(),
        _ => false,
    };
    if !ok {
        eprintln!(
            "error: --planner {p}: not a planner for the task of {} (script needs [[task.step]], progressive_ga/vsga/rrt_connect [task.reach] or [task.climb], two_grade [task.climb])",
            scenario.display()
        );
        return Err(EXIT_BAD_INPUT);
    }
    sc.task.planner = p.to_string();
    Ok(())
}

/// Loads a scenario and its robot model, with `planner` in place of the scenario's own.
/// Err: the exit code (the message is printed): 2 on bad input, 1 otherwise.
fn load(path: &Path, planner: Option<&str>) -> Result<(Scenario, RobotModel), u8> {
    let loaded =
        Scenario::load(path).and_then(|sc| RobotModel::load(&sc.model_path).map(|m| (sc, m)));
    let (mut sc, model) = loaded.map_err(|e| {
        eprintln!("error: {e}");
        if e.is_bad_input() {
            EXIT_BAD_INPUT
        } else {
            1
        }
    })?;
    if let Some(p) = planner {
        override_planner(&mut sc, p, path)?;
    }
    Ok((sc, model))
}

/// `trilimb run`: returns 0 pass, 1 fail, 2 bad input.
pub fn run(args: &RunArgs) -> u8 {
    let (sc, model) = match load(&args.scenario, args.planner.as_deref()) {
        Ok(x) => x,
        Err(code) => return code,
    };
    let seed_used = args.seed.unwrap_or(sc.seed);
    let mut recorder = None;
    if args.record {
        let path = args
            .out
            .clone()
            .unwrap_or_else(|| default_log_path(&sc.name, seed_used));
        match Recorder::create(&path, args.command_line.clone()) {
            Ok(r) => recorder = Some(r),
            Err(e) => {
                eprintln!("error: {e}");
                return 1;
            }
        }
    }
    let operator = match &args.live {
        Some(addr) => {
            match crate::record::live::serve(&mut recorder, addr, args.rate, &args.command_line) {
                Ok(inbox) => Some(inbox),
                Err(e) => {
                    eprintln!("error: {e}");
                    return EXIT_BAD_INPUT;
                }
            }
        }
        None => None,
    };
    if args.progress {
        eprintln!(
            "trilimb {}: scenario '{}' (seed {seed_used}), {} s at dt {} s, {} Hz control",
            env!("CARGO_PKG_VERSION"),
            sc.name,
            sc.duration,
            sc.sim.dt,
            sc.sim.control_rate
        );
    }
    let opts = RunOptions {
        seed: args.seed,
        progress: args.progress,
        stop: Some(stop_flag()),
        max_wall: Some(args.max_wall),
        operator,
    };
    let observer: &mut dyn RunObserver = match recorder.as_mut() {
        Some(r) => r,
        None => &mut NoObserver,
    };
    let r = run_observed(&model, &sc, &opts, observer);
    println!("{} {} (seed {})", r.verdict.status.label(), sc.name, r.seed);
    for c in &r.verdict.criteria {
        println!(
            "  [{}] {:<24} {}  (expected {})",
            if c.passed { "ok" } else { "FAIL" },
            c.name,
            c.measured,
            c.expected
        );
    }
    for (limb, pull, shear, peel) in &r.metrics.peak_cup_loads {
        println!("  cup {limb} peak load while held: pull {pull:.1} N, shear {shear:.1} N, peel {peel:.2} N·m");
    }
    println!(
        "  simulated {:.3} s in {:.2} s wall ({:.1}x real time)",
        r.metrics.sim_time,
        r.wall_time,
        r.metrics.sim_time / r.wall_time.max(1e-9)
    );
    if let Some(mut rec) = recorder.filter(|r| r.has_file()) {
        match rec.close() {
            Ok(()) => println!("  log: {}", rec.path().display()),
            Err(e) => {
                eprintln!("error: {e}");
                return 1;
            }
        }
    }
    if r.verdict.passed() {
        0
    } else {
        1
    }
}

/// `trilimb inspect`: 0 when the file reads, 2 when it is not a readable MCAP file.
pub fn inspect(path: &Path, json: bool) -> u8 {
    match inspect_log(path) {
        Ok(rep) => {
            if json {
                println!("{}", serde_json::to_string_pretty(&rep).unwrap_or_default());
            } else {
                print!("{rep}");
            }
            0
        }
        Err(e) => {
            eprintln!("error: {e}");
            EXIT_BAD_INPUT
        }
    }
}

/// One configuration of `trilimb model --fk`.
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct FkConfig {
    name: String,
    #[serde(default)]
    q: std::collections::BTreeMap<String, f64>,
    #[serde(default)]
    base: Option<FkBase>,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct FkBase {
    xyz: [f64; 3],
    /// w, x, y, z
    wxyz: [f64; 4],
}

/// `trilimb model [MODEL] [--fk CONFIGS.json]`: prints the model, or the world pose of
/// every link for each configuration (JSON). 0 ok, 2 bad input.
pub fn model(path: &Path, fk: Option<&Path>) -> u8 {
    let m = match RobotModel::load(path) {
        Ok(m) => m,
        Err(e) => {
            eprintln!("error: {e}");
            return EXIT_BAD_INPUT;
        }
    };
    let Some(fk) = fk else {
        print!("{}", describe_model(&m));
        return 0;
    };
    let bad = |loc: String, problem: String| {
        eprintln!("error: bad input: {}: {loc}: {problem}", fk.display());
        EXIT_BAD_INPUT
    };
    let text = match crate::error::read_text(fk, 16 << 20) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("error: {e}");
            return EXIT_BAD_INPUT;
        }
    };
    let configs: Vec<FkConfig> = match serde_json::from_str(&text) {
        Ok(c) => c,
        Err(e) => return bad(format!("line {}", e.line()), e.to_string()),
    };
    let mut out = Vec::new();
    for (i, c) in configs.iter().enumerate() {
        let mut q = vec![0.0; m.joints.len()];
        for (name, v) in &c.q {
            let Some(j) = m.joint_id(name) else {
                return bad(
                    format!("[{i}].q.{name}"),
                    "no such joint in the model".into(),
                );
            };
            if !v.is_finite() {
                return bad(
                    format!("[{i}].q.{name}"),
                    format!("angle must be finite, got {v}"),
                );
            }
            q[j] = *v;
        }
        let base = match &c.base {
            None => nalgebra::Isometry3::identity(),
            Some(b) => {
                let quat = nalgebra::Quaternion::new(b.wxyz[0], b.wxyz[1], b.wxyz[2], b.wxyz[3]);
                if b.xyz.iter().chain(b.wxyz.iter()).any(|v| !v.is_finite()) || quat.norm() < 1e-12
                {
                    return bad(
                        format!("[{i}].base"),
                        "xyz and wxyz must be finite and wxyz non-zero".into(),
                    );
                }
                nalgebra::Isometry3::from_parts(
                    nalgebra::Translation3::from(nalgebra::Vector3::from(b.xyz)),
                    nalgebra::UnitQuaternion::from_quaternion(quat),
                )
            }
        };
        let poses = crate::kin::forward(&m, &base, &q);
        let links: serde_json::Map<String, serde_json::Value> = m
            .links
            .iter()
            .zip(&poses)
            .map(|(l, p)| {
                let t = p.translation.vector;
                let r = p.rotation.quaternion();
                (
                    l.name.clone(),
                    serde_json::json!({"xyz": [t.x, t.y, t.z], "wxyz": [r.w, r.i, r.j, r.k]}),
                )
            })
            .collect();
        out.push(serde_json::json!({"name": c.name, "links": links}));
    }
    println!("{}", serde_json::to_string_pretty(&out).unwrap_or_default());
    0
}

fn describe_model(m: &RobotModel) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "model '{}' ({}, {})",
        m.name,
        m.urdf_path.display(),
        m.sidecar_path.display()
    );
    let _ = writeln!(
        s,
        "links ({}), total mass {:.3} kg:",
        m.links.len(),
        m.total_mass()
    );
    for l in &m.links {
        let _ = writeln!(
            s,
            "  {:<22} {:>7.3} kg  com [{:.4}, {:.4}, {:.4}] m  {} collision shape(s)",
            l.name,
            l.mass,
            l.com.x,
            l.com.y,
            l.com.z,
            l.collision.len()
        );
    }
    let _ = writeln!(s, "joints ({}):", m.joints.len());
    for j in &m.joints {
        let _ = writeln!(
            s,
            "  {:<16} {:<6} {} -> {}  axis [{:.0}, {:.0}, {:.0}]  limits [{:.1}, {:.1}] deg  effort {} N·m  velocity {} rad/s",
            j.name,
            match j.drive {
                crate::model::JointDrive::Worm => "worm",
                crate::model::JointDrive::Ankle => "ankle",
            },
            m.links[j.parent].name,
            m.links[j.child].name,
            j.axis.x,
            j.axis.y,
            j.axis.z,
            j.lower.to_degrees(),
            j.upper.to_degrees(),
            j.effort,
            j.velocity
        );
    }
    let w = m.worm;
    let _ = writeln!(s, "worm actuators: speed {} rad/s, drive {} N·m, hold {} N·m, stiffness {} N·m/rad, damping {} N·m·s/rad, stall at {} deg", w.speed_limit, w.drive_torque, w.hold_torque, w.stiffness, w.damping, w.stall_error_deg);
    let a = m.ankle;
    let _ = writeln!(
        s,
        "ankles: spring {} N·m/rad, brake {} N·m/rad",
        a.stiffness, a.brake_stiffness
    );
    let c = m.cup;
    let _ = writeln!(s, "cups: radius {} m, pull-off {} N, shear {} N, peel {} N·m over {} s; attach within {} m, {} deg, {} m/s, after {} s", m.cup_geom.radius, c.pull_off, c.shear, c.peel, c.load_window, c.attach_distance, c.attach_max_tilt_deg, c.attach_max_speed, c.vacuum_delay);
    for l in &m.limbs {
        let _ = writeln!(
            s,
            "limb {}: worm {}, {}, {}; cup {}",
            l.name,
            m.joints[l.worm[0]].name,
            m.joints[l.worm[1]].name,
            m.joints[l.worm[2]].name,
            m.links[l.cup_link].name
        );
    }
    let _ = writeln!(s, "contact spheres: {}", m.contact_spheres.len());
    let map: Vec<String> = m
        .paper_joint_map
        .iter()
        .map(|(n, r)| format!("θ{n} = {}", ["hip yaw", "hip pitch", "knee"][*r]))
        .collect();
    let _ = writeln!(s, "paper joint map (moving limb): {}", map.join(", "));
    s
}

/// `trilimb compare SCENARIO --planners a,b --seeds A..B [--json]`: 0 when it ran, 2 on bad
/// input.
pub fn compare(path: &Path, planners: &str, seeds: &str, json: bool) -> u8 {
    let (sc, model) = match load(path, None) {
        Ok(x) => x,
        Err(code) => return code,
    };
    let planners: Vec<String> = planners
        .split(',')
        .map(|p| p.trim().to_string())
        .filter(|p| !p.is_empty())
        .collect();
    for p in &planners {
        if !["progressive_ga", "vsga"].contains(&p.as_str()) {
            eprintln!("error: --planners: '{p}' is not a reach planner (progressive_ga, vsga)");
            return EXIT_BAD_INPUT;
        }
    }
    if sc.task.reach.is_none() {
        eprintln!(
            "error: {}: task.reach: compare needs a reach task",
            path.display()
        );
        return EXIT_BAD_INPUT;
    }
    let range: Option<(u64, u64)> = seeds
        .split_once("..")
        .and_then(|(a, b)| Some((a.trim().parse().ok()?, b.trim().parse().ok()?)));
    let Some((a, b)) = range.filter(|(a, b)| a < b) else {
        eprintln!("error: --seeds: '{seeds}' is not a range A..B with A < B (B excluded)");
        return EXIT_BAD_INPUT;
    };
    let seeds: Vec<u64> = (a..b).collect();
    let (runs, summaries) = crate::compare::compare(&model, &sc, &planners, &seeds);
    if json {
        println!(
            "{}",
            serde_json::json!({"scenario": sc.name, "summary": summaries, "runs": runs})
        );
    } else {
        print!("{}", crate::compare::table(&sc.name, &summaries));
    }
    0
}

/// Options of `trilimb suite`.
pub struct SuiteArgs {
    pub dir: PathBuf,
    pub json: bool,
    pub junit: Option<PathBuf>,
    pub threads: usize,
    pub record: bool,
    pub max_wall: f64,
    pub command_line: String,
}

/// `trilimb suite [DIR]`: 0 when every scenario passes, 2 when a file is bad input (or the
/// folder cannot be read), else 1.
pub fn suite(args: &SuiteArgs) -> u8 {
    let files = match crate::suite::discover(&args.dir) {
        Ok(f) if !f.is_empty() => f,
        Ok(_) => {
            eprintln!("error: {}: no scenario files (*.toml)", args.dir.display());
            return EXIT_BAD_INPUT;
        }
        Err(e) => {
            eprintln!("error: {}: cannot read the folder: {e}", args.dir.display());
            return EXIT_BAD_INPUT;
        }
    };
    let opts = crate::suite::SuiteOptions {
        record: args.record,
        threads: args.threads,
        stop: stop_flag(),
        max_wall: args.max_wall,
        progress: !args.json,
        command_line: args.command_line.clone(),
    };
    let cases = crate::suite::run_suite(&files, &opts);
    if let Some(path) = &args.junit {
        let name = format!("trilimb suite {}", args.dir.display());
        if let Err(e) = std::fs::write(path, crate::suite::junit(&name, &cases)) {
            eprintln!(
                "error: {}: cannot write the JUnit report: {e}",
                path.display()
            );
            return 1;
        }
    }
    if args.json {
        for c in &cases {
            println!("{}", serde_json::to_string(c).unwrap_or_default());
        }
    } else {
        print!("{}", crate::suite::table(&cases));
    }
    if opts.stop.load(Ordering::SeqCst) {
        let done = cases.iter().filter(|c| c.status != "not_run").count();
        eprintln!(
            "interrupted: {done} of {} scenarios ran (their logs are finished)",
            cases.len()
        );
    }
    crate::suite::exit_code(&cases)
}

/// Options of `trilimb sweep`.
pub struct SweepArgs {
    pub scenario: PathBuf,
    pub runs: u64,
    pub seed: u64,
    pub planner: Option<String>,
    pub shard: Option<String>,
    pub threads: usize,
    pub json: bool,
    pub record: String,
    pub max_wall: f64,
    pub command_line: String,
    /// `--vary KEY=FROM:TO:STEP`: the runs for each value of a scenario key.
    pub vary: Option<String>,
    /// `--report DIR`: the sweep's figures.
    pub report: Option<PathBuf>,
}

/// `trilimb sweep`: 0 when it ran (whatever the success rate), 2 on bad input.
pub fn sweep(args: &SweepArgs) -> u8 {
    let (sc, model) = match load(&args.scenario, args.planner.as_deref()) {
        Ok(x) => x,
        Err(code) => return code,
    };
    let shard = match &args.shard {
        Some(s) => match crate::sweep::parse_shard(s) {
            Ok(x) => Some(x),
            Err(e) => {
                eprintln!("error: {e}");
                return EXIT_BAD_INPUT;
            }
        },
        None => match crate::sweep::shard_from_env(|k| std::env::var(k).ok()) {
            Ok(x) => x,
            Err(e) => {
                eprintln!("error: {e}");
                return EXIT_BAD_INPUT;
            }
        },
    };
    let record = match args.record.as_str() {
        "all" => crate::sweep::RecordMode::All,
        "failing" => crate::sweep::RecordMode::Failing,
        "none" => crate::sweep::RecordMode::None,
        other => {
            eprintln!("error: --record {other}: expected all, failing or none");
            return EXIT_BAD_INPUT;
        }
    };
    let opts = crate::sweep::SweepOptions {
        runs: args.runs,
        base_seed: args.seed,
        shard,
        threads: args.threads,
        record,
        stop: stop_flag(),
        max_wall: args.max_wall,
        progress: true,
        command_line: args.command_line.clone(),
    };
    let lines = match crate::report::vary_or_sweep(&model, &sc, args.vary.as_deref(), &opts) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("error: {e}");
            return EXIT_BAD_INPUT;
        }
    };
    if args.json {
        for l in &lines {
            println!("{}", serde_json::to_string(l).unwrap_or_default());
        }
        eprint!("{}", crate::sweep::report(&lines));
    } else {
        print!("{}", crate::sweep::report(&lines));
    }
    if let Some(dir) = &args.report {
        if let Err(e) = crate::report::print_written(crate::report::sweep_report(&lines, dir)) {
            eprintln!("error: {e}");
            return 1;
        }
    }
    if opts.stop.load(Ordering::SeqCst) {
        eprintln!(
            "interrupted: {} of {} runs completed",
            lines.len(),
            crate::sweep::seeds(args.seed, args.runs, shard).len()
        );
        return 1;
    }
    0
}

/// `trilimb merge RESULTS...`: the report of shard outputs together (with --json the run
/// lines in seed order); 2 when a file is unreadable or not sweep output.
pub fn merge(files: &[PathBuf], json: bool) -> u8 {
    match crate::sweep::merge(files) {
        Ok(lines) => {
            if json {
                for l in &lines {
                    println!("{}", serde_json::to_string(l).unwrap_or_default());
                }
                eprint!("{}", crate::sweep::report(&lines));
            } else {
                print!("{}", crate::sweep::report(&lines));
            }
            0
        }
        Err(e) => {
            eprintln!("error: {e}");
            EXIT_BAD_INPUT
        }
    }
}
