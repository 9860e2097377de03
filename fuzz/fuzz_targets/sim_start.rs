//! The simulation's start from a fuzzed scenario: the world, the robot's start, the
//! physics settings and one obstacle come from the input; a scenario the validator accepts
//! is run for 100 physics steps (0.1 s at 1 ms) through `trilimb::run::run`. It may be
//! refused; once accepted it must run to a verdict (`physics_diverged` is a verdict)
//! without a panic.
#![no_main]
use libfuzzer_sys::{arbitrary, fuzz_target};
use std::sync::OnceLock;

/// Mostly values in the ranges a scenario may hold (so that most inputs run), with one
/// field at a time replaced by an arbitrary float (so that the edges are tried too).
#[derive(Debug, arbitrary::Arbitrary)]
struct Input {
    /// cm/s² per component (±327 m/s²).
    gravity: [i16; 3],
    /// 0.01 per unit.
    floor_friction: u8,
    /// Wall x, height, width in cm.
    wall: Option<(u8, u8, u8)>,
    /// mm.
    base_xy: [i8; 2],
    base_yaw_deg: i16,
    /// Hip pitch and knee in degrees.
    stance: [i8; 2],
    hip_yaw: [i8; 3],
    /// Which two or three cups hold (bits a, b, c).
    attached: u8,
    solver_iterations: u8,
    articulation: u8,
    /// Obstacle: position (cm), radius (mm), spawn (ms), velocity (cm/s).
    obstacle: Option<([i8; 3], u8, u8, [i8; 3])>,
    /// One of the numbers above (index mod 20) replaced by this float.
    raw: Option<(u8, f64)>,
    seed: u64,
}

fn model() -> &'static trilimb::model::RobotModel {
    static M: OnceLock<trilimb::model::RobotModel> = OnceLock::new();
    M.get_or_init(|| {
        trilimb::model::RobotModel::from_texts(
            std::path::Path::new("models/three_limb.toml"),
            include_str!("../../models/three_limb.toml"),
            std::path::Path::new("models/three_limb.urdf"),
            include_str!("../../models/three_limb.urdf").to_string(),
        )
        .expect("the bundled model loads")
    })
}

/// A float as TOML writes it.
fn f(v: f64) -> String {
    if v.is_nan() {
        "nan".into()
    } else if v.is_infinite() {
        if v > 0.0 { "inf" } else { "-inf" }.into()
    } else {
        format!("{v:e}")
    }
}

fn list(v: &[f64]) -> String {
    format!(
        "[{}]",
        v.iter().map(|x| f(*x)).collect::<Vec<_>>().join(", ")
    )
}

/// Accepted scenarios run so far (printed every 1,000 with TRILIMB_FUZZ_STATS set).
static RUNS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

fuzz_target!(|i: Input| {
    let (raw_at, raw) = i
        .raw
        .map_or((usize::MAX, 0.0), |(k, v)| (usize::from(k % 20), v));
    let pick = |k: usize, v: f64| if k == raw_at { raw } else { v };
    let attached: Vec<String> = ["a", "b", "c"]
        .iter()
        .enumerate()
        .filter(|(k, _)| i.attached & (1 << k) != 0)
        .map(|(_, l)| format!("\"{l}\""))
        .collect();
    let gravity: Vec<f64> = (0..3)
        .map(|k| pick(k, f64::from(i.gravity[k]) / 100.0))
        .collect();
    let mut text = format!(
        "name = \"fuzz\"\nseed = 1\nduration = 0.1\n\n[world]\ngravity = {}\nfloor_friction = {}\n",
        list(&gravity),
        f(pick(3, f64::from(i.floor_friction) / 100.0))
    );
    if let Some((x, h, w)) = i.wall {
        text += &format!(
            "[world.wall]\nx = {}\nheight = {}\nwidth = {}\n",
            f(pick(4, f64::from(x) / 100.0)),
            f(pick(5, f64::from(h) / 100.0)),
            f(pick(6, f64::from(w) / 100.0))
        );
    }
    text += &format!(
        "\n[robot]\nmodel = \"three_limb.toml\"\nbase_xy = {}\nbase_yaw_deg = {}\nstance_hip_pitch_deg = {}\nstance_knee_deg = {}\nstance_hip_yaw_deg = {}\nattached = [{}]\n",
        list(&[
            pick(7, f64::from(i.base_xy[0]) / 1000.0),
            pick(8, f64::from(i.base_xy[1]) / 1000.0)
        ]),
        f(pick(9, f64::from(i.base_yaw_deg))),
        f(pick(10, f64::from(i.stance[0]))),
        f(pick(11, -f64::from(i.stance[1]).abs() - 60.0)),
        list(&[
            pick(12, f64::from(i.hip_yaw[0]) / 2.0),
            pick(13, f64::from(i.hip_yaw[1]) / 2.0),
            pick(14, f64::from(i.hip_yaw[2]) / 2.0)
        ]),
        attached.join(", ")
    );
    text += &format!(
        "\n[sim]\ndt = 0.001\ncontrol_rate = 100\nsolver_iterations = {}\narticulation = \"{}\"\n",
        1 + i.solver_iterations % 8,
        ["multibody", "hybrid", "impulse", "per_leg"][usize::from(i.articulation % 4)]
    );
    text += "\n[task]\nplanner = \"script\"\n[[task.step]]\nkind = \"hold\"\nduration = 0.05\n";
    if let Some((xyz, r, spawn, v)) = i.obstacle {
        let p: Vec<f64> = (0..3).map(|k| f64::from(xyz[k]) / 100.0).collect();
        let q: Vec<f64> = (0..3)
            .map(|k| p[k] + f64::from(v[k]) / 100.0 * 0.05)
            .collect();
        text += &format!(
            "\n[[obstacle]]\nname = \"o\"\nshape = \"sphere\"\nradius = {}\nspawn = {}\nxyz = {}\npath = [{{ t = 0.0, xyz = {} }}, {{ t = 0.05, xyz = {} }}]\n",
            f(pick(15, f64::from(r) / 1000.0)),
            f(pick(16, f64::from(spawn) / 1000.0 * 0.1)),
            list(&p),
            list(&p),
            list(&[pick(17, q[0]), pick(18, q[1]), pick(19, q[2])])
        );
    }
    text += "\n[criteria]\nno_cup_lost = true\n";
    let path = std::path::Path::new("models/fuzz.toml");
    let sc = match trilimb::scenario::Scenario::parse(path, text) {
        Ok(sc) => sc,
        Err(e) => {
            if std::env::var_os("TRILIMB_FUZZ_REFUSED").is_some() {
                eprintln!("refused: {e}");
            }
            return;
        }
    };
    if sc.check_model(model()).is_err() {
        return;
    }
    let opts = trilimb::run::RunOptions {
        seed: Some(i.seed),
        max_wall: Some(10.0),
        ..Default::default()
    };
    let r = trilimb::run::run(model(), &sc, &opts);
    assert!(r.steps <= 100, "{} steps", r.steps);
    let n = RUNS.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
    if n % 1000 == 0 && std::env::var_os("TRILIMB_FUZZ_STATS").is_some() {
        eprintln!("sim_start: {n} scenarios run");
    }
});
