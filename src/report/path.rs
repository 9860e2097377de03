//! The cup-path figure: the moving cup's measured path and the planned ones, seen from
//! above and from the side, with every obstacle drawn along its own path (the outline of
//! its real shape where it appeared, where it came closest to the robot, and where it was
//! last) and the steel surfaces seen edge-on.

use super::plot::{Figure, Panel, Series, Style};
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use serde_json::Value;
use std::collections::{BTreeMap, HashMap};

/// Points on a circle's outline (a sphere's, a cylinder rim's).
const RING: usize = 32;
/// m: an obstacle whose centre stays this close to where it appeared did not move.
const MOVED: f64 = 1e-3;
/// m: the least extent of a view (a cup that stood still is a dot in 10 cm).
const MIN_VIEW: f64 = 0.1;

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

fn arr(v: &Value) -> &[Value] {
    v.as_array().map(Vec::as_slice).unwrap_or(&[])
}

fn v3(v: &Value) -> Vector3<f64> {
    Vector3::new(f(&v["x"]), f(&v["y"]), f(&v["z"]))
}

fn iso(t: &Value, rot: &Value) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(v3(t)),
        UnitQuaternion::from_quaternion(Quaternion::new(
            f(&rot["w"]),
            f(&rot["x"]),
            f(&rot["y"]),
            f(&rot["z"]),
        )),
    )
}

/// World pose of `frame` from one `/tf` message (parent → child chains up to `world`).
pub fn world_pose(tf: &Value, frame: &str) -> Option<Isometry3<f64>> {
    let map: HashMap<&str, (&str, Isometry3<f64>)> = arr(&tf["transforms"])
        .iter()
        .map(|t| {
            (
                t["child_frame_id"].as_str().unwrap_or(""),
                (
                    t["parent_frame_id"].as_str().unwrap_or(""),
                    iso(&t["translation"], &t["rotation"]),
                ),
            )
        })
        .collect();
    let mut pose = Isometry3::identity();
    let mut fr = frame;
    for _ in 0..64 {
        if fr == "world" {
            return Some(pose);
        }
        let (parent, p) = map.get(fr)?;
        pose = p * pose;
        fr = parent;
    }
    None
}

/// A shape's points whose projections' convex hull is its outline in any view: the corners
/// of boxes, the rims of cylinders, and (per view) the great circles of spheres.
#[derive(Debug, Clone, Default)]
struct Shape {
    /// Corners and rim points (obstacle frame).
    points: Vec<Vector3<f64>>,
    /// Sphere centres (obstacle frame) and radii.
    balls: Vec<(Vector3<f64>, f64)>,
}

/// The shape of a scene entity from its primitives.
fn shape(e: &Value) -> Shape {
    let mut s = Shape::default();
    let pose = |p: &Value| iso(&p["pose"]["position"], &p["pose"]["orientation"]);
    for c in arr(&e["cubes"]) {
        let (p, h) = (pose(c), v3(&c["size"]) / 2.0);
        for k in 0..8 {
            let sign = |b: usize| if k & b == 0 { -1.0 } else { 1.0 };
            let corner = Point3::new(sign(1) * h.x, sign(2) * h.y, sign(4) * h.z);
            s.points.push((p * corner).coords);
        }
    }
    for c in arr(&e["cylinders"]) {
        let (p, z) = (pose(c), v3(&c["size"]));
        for end in [-0.5, 0.5] {
            for k in 0..RING {
                let a = k as f64 * std::f64::consts::TAU / RING as f64;
                let rim = Point3::new(z.x / 2.0 * a.cos(), z.y / 2.0 * a.sin(), end * z.z);
                s.points.push((p * rim).coords);
            }
        }
    }
    for b in arr(&e["spheres"]) {
        let r = f(&b["size"]["x"]) / 2.0;
        s.balls.push((pose(b).translation.vector, r));
    }
    s
}

/// Convex hull (Andrew's monotone chain), counter-clockwise.
fn hull(mut pts: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    pts.retain(|p| p.0.is_finite() && p.1.is_finite());
    pts.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let cross = |o: (f64, f64), a: (f64, f64), b: (f64, f64)| {
        (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
    };
    let mut out: Vec<(f64, f64)> = Vec::new();
    for pass in 0..2 {
        let start = out.len();
        let iter: Box<dyn Iterator<Item = &(f64, f64)>> = if pass == 0 {
            Box::new(pts.iter())
        } else {
            Box::new(pts.iter().rev())
        };
        for &p in iter {
            while out.len() >= start + 2 && cross(out[out.len() - 2], out[out.len() - 1], p) <= 0.0
            {
                out.pop();
            }
            out.push(p);
        }
        out.pop();
    }
    out
}

/// The outline of `s` at `pose` seen along the third axis of the view (`a`, `b`).
fn footprint(s: &Shape, pose: &Isometry3<f64>, a: usize, b: usize) -> Vec<(f64, f64)> {
    let mut pts: Vec<(f64, f64)> = s
        .points
        .iter()
        .map(|p| {
            let w = pose * Point3::from(*p);
            (w[a], w[b])
        })
        .collect();
    for (c, r) in &s.balls {
        let w = pose * Point3::from(*c);
        for k in 0..RING {
            let t = k as f64 * std::f64::consts::TAU / RING as f64;
            pts.push((w[a] + r * t.cos(), w[b] + r * t.sin()));
        }
    }
    hull(pts)
}

/// One obstacle through the run: its shape, its pose at every `/tf` message it is in, and
/// the time of its closest approach to the robot.
struct Track {
    shape: Shape,
    poses: Vec<(f64, Isometry3<f64>)>,
    closest: Option<f64>,
}

fn tracks(
    tf: &[(f64, &Value)],
    scenes: &[(f64, &Value)],
    clearance: &[(f64, &Value)],
) -> BTreeMap<String, Track> {
    let mut out: BTreeMap<String, Track> = BTreeMap::new();
    for (_, s) in scenes {
        for e in arr(&s["entities"]) {
            let id = e["id"].as_str().unwrap_or("");
            if let Some(name) = id.strip_prefix("obstacle/") {
                out.entry(name.to_string()).or_insert_with(|| Track {
                    shape: shape(e),
                    poses: Vec::new(),
                    closest: None,
                });
            }
        }
    }
    for (t, m) in tf {
        for (name, track) in out.iter_mut() {
            if let Some(p) = world_pose(m, &format!("obstacle/{name}")) {
                track.poses.push((*t, p));
            }
        }
    }
    for (name, track) in out.iter_mut() {
        let mut best = (f64::INFINITY, None);
        for (t, c) in clearance {
            for o in arr(&c["obstacles"]) {
                let d = f(&o["distance"]);
                if o["obstacle"].as_str() == Some(name.as_str()) && d < best.0 {
                    best = (d, Some(*t));
                }
            }
        }
        track.closest = best.1;
    }
    out
}

/// The pose of a track nearest to time `t`.
fn pose_at(track: &Track, t: f64) -> Option<Isometry3<f64>> {
    track
        .poses
        .iter()
        .min_by(|a, b| (a.0 - t).abs().total_cmp(&(b.0 - t).abs()))
        .map(|p| p.1)
}

/// A steel surface from its `/scene` entity: the plate's centre and its thin axis.
struct Plate {
    name: String,
    centre: Vector3<f64>,
    /// Unit normal (either sign) and half the plate's thickness (m).
    normal: Vector3<f64>,
    half_thickness: f64,
}

fn plates(scenes: &[(f64, &Value)]) -> Vec<Plate> {
    let Some((_, s)) = scenes.first() else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for e in arr(&s["entities"]) {
        let Some(name) = e["id"].as_str().and_then(|i| i.strip_prefix("surface/")) else {
            continue;
        };
        for c in arr(&e["cubes"]) {
            let size = v3(&c["size"]);
            let p = iso(&c["pose"]["position"], &c["pose"]["orientation"]);
            let k = size.imin();
            let mut axis = Vector3::zeros();
            axis[k] = 1.0;
            out.push(Plate {
                name: name.to_string(),
                centre: p.translation.vector,
                normal: p.rotation * axis,
                half_thickness: size[k] / 2.0,
            });
        }
    }
    out
}

/// The face of `plate` seen edge-on in view (`a`, `b`), as a segment across `(lo, hi)`
/// of the view's data, on the side of the plate that faces `towards`. None: the view
/// looks at the plate face-on.
fn edge(
    plate: &Plate,
    a: usize,
    b: usize,
    lo: (f64, f64),
    hi: (f64, f64),
    towards: Vector3<f64>,
) -> Option<Vec<(f64, f64)>> {
    let n = plate.normal;
    let side = if (towards - plate.centre).dot(&n) >= 0.0 {
        1.0
    } else {
        -1.0
    };
    let face = plate.centre + n * side * plate.half_thickness;
    if n[a].abs() >= n[b].abs() && n[a].abs() > 0.5 {
        // n_a (x - face_a) + n_b (y - face_b) = 0, with n_b ≈ 0: x = face_a.
        Some(vec![(face[a], lo.1), (face[a], hi.1)])
    } else if n[b].abs() > 0.5 {
        Some(vec![(lo.0, face[b]), (hi.0, face[b])])
    } else {
        None
    }
}

/// The cup-path figure of limb `limb`.
pub fn figure(
    tf: &[(f64, &Value)],
    scenes: &[(f64, &Value)],
    plans: &[(f64, &Value)],
    clearance: &[(f64, &Value)],
    limbs: &[String],
    scenario: &str,
) -> Figure {
    let paths: Vec<(&String, Vec<Vector3<f64>>)> = limbs
        .iter()
        .map(|limb| {
            let cup = format!("{limb}_cup");
            let path = tf
                .iter()
                .step_by(5)
                .filter_map(|(_, m)| world_pose(m, &cup).map(|p| p.translation.vector))
                .collect();
            (limb, path)
        })
        .collect();
    let all: Vec<&Vector3<f64>> = paths.iter().flat_map(|p| &p.1).collect();
    let tracks = tracks(tf, scenes, clearance);
    let plates = plates(scenes);
    let planned: Vec<Vec<Vector3<f64>>> = plans
        .iter()
        .map(|(_, p)| {
            arr(&p["poses"])
                .iter()
                .map(|q| v3(&q["position"]))
                .collect()
        })
        .collect();
    let centroid = all.iter().copied().sum::<Vector3<f64>>() / all.len().max(1) as f64;
    let view = |title: &str, a: usize, b: usize, la: &str, lb: &str| {
        let mut series: Vec<Series> = paths
            .iter()
            .enumerate()
            .map(|(k, (limb, path))| {
                Series::new(
                    format!("cup {limb} (measured)"),
                    path.iter().map(|p| (p[a], p[b])).collect(),
                    Style::Line,
                    if k == 0 { 0 } else { 4 + k },
                )
            })
            .collect();
        for (i, pl) in planned.iter().enumerate() {
            series.push(Series::new(
                if i == 0 { "planned cup path(s)" } else { "" },
                pl.iter().map(|p| (p[a], p[b])).collect(),
                Style::Dashed,
                2,
            ));
        }
        for (k, (name, tr)) in tracks.iter().enumerate() {
            let colour = 1 + if k == 0 { 0 } else { k + 2 };
            let first = tr.poses.first().map(|p| p.1.translation.vector);
            let moved = tr
                .poses
                .iter()
                .any(|(_, p)| first.is_some_and(|f| (p.translation.vector - f).norm() > MOVED));
            if !moved {
                if let Some((_, p)) = tr.poses.first() {
                    series.push(Series::new(
                        format!("{name} (did not move)"),
                        footprint(&tr.shape, p, a, b),
                        Style::Outline,
                        colour,
                    ));
                }
                continue;
            }
            {
                series.push(Series::new(
                    format!("{name}: centre's path"),
                    tr.poses
                        .iter()
                        .map(|(_, p)| (p.translation.vector[a], p.translation.vector[b]))
                        .collect(),
                    Style::Dashed,
                    colour,
                ));
            }
            let (first, last) = (tr.poses.first(), tr.poses.last());
            let mut at: Vec<(&str, Option<Isometry3<f64>>)> =
                vec![("at spawn", first.map(|p| p.1))];
            if let Some(t) = tr.closest {
                at.push(("closest to the robot", pose_at(tr, t)));
            }
            if tr.poses.len() > 1 {
                at.push(("last seen", last.map(|p| p.1)));
            }
            let said = at
                .iter()
                .filter(|(_, p)| p.is_some())
                .map(|(w, _)| *w)
                .collect::<Vec<_>>()
                .join(", ");
            for (i, (_, pose)) in at.iter().enumerate() {
                if let Some(p) = pose {
                    series.push(Series::new(
                        if i == 0 {
                            format!("{name} ({said})")
                        } else {
                            String::new()
                        },
                        footprint(&tr.shape, p, a, b),
                        Style::Outline,
                        colour,
                    ));
                }
            }
        }
        // The surfaces across the data's extent (and a margin).
        let (mut lo, mut hi) = (
            (f64::INFINITY, f64::INFINITY),
            (f64::NEG_INFINITY, f64::NEG_INFINITY),
        );
        for s in &series {
            for p in &s.points {
                lo = (lo.0.min(p.0), lo.1.min(p.1));
                hi = (hi.0.max(p.0), hi.1.max(p.1));
            }
        }
        if lo.0.is_finite() {
            let m = 0.25 * (hi.0 - lo.0).max(hi.1 - lo.1).max(0.05);
            let (lo, hi) = ((lo.0 - m, lo.1 - m), (hi.0 + m, hi.1 + m));
            for pl in &plates {
                if let Some(seg) = edge(pl, a, b, lo, hi, centroid) {
                    series.push(Series::new(
                        format!("{} (steel surface)", pl.name),
                        seg,
                        Style::Surface,
                        0,
                    ));
                }
            }
        }
        Panel {
            title: title.into(),
            x_label: la.into(),
            y_label: lb.into(),
            series,
            equal_aspect: true,
            min_span: MIN_VIEW,
            ..Panel::default()
        }
    };
    Figure {
        name: "cup_path".into(),
        title: format!(
            "{scenario}: the moving {}, planned paths, obstacles",
            if paths.len() > 1 {
                "cups' paths"
            } else {
                "cup's path"
            }
        ),
        panels: vec![
            view("top view (x–y)", 0, 1, "x (m)", "y (m)"),
            view("side view (x–z)", 0, 2, "x (m)", "z (m)"),
        ],
        columns: 2,
        panel_size: (620, 560),
    }
}
