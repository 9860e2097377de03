//! The figures of one run, from its log (decoded by its own schemas, `record::decode`).

use super::plot::{Figure, HLine, Panel, Series, Style};
use crate::record::{decode, topic};
use serde_json::Value;
use std::collections::BTreeMap;

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

fn arr(v: &Value) -> &[Value] {
    v.as_array().map(Vec::as_slice).unwrap_or(&[])
}

/// The figures a log holds data for.
pub fn figures(bytes: &[u8], scenario: &str) -> Result<Vec<Figure>, String> {
    let msgs = decode::read(bytes, &[])?;
    let on = |t: &str| -> Vec<(f64, &Value)> {
        msgs.iter()
            .filter(|m| m.topic == t)
            .map(|m| (m.time, &m.value))
            .collect()
    };
    let mut out = Vec::new();
    let joints = on(topic::JOINT_STATES);
    let moving = moving_limbs(&joints);
    let limb = moving.first().cloned();
    if let Some(l) = &limb {
        out.push(joint_figure(&joints, l, scenario));
    }
    let gens = on(topic::PLANNER);
    if !gens.is_empty() {
        out.push(fitness_figure(&gens, scenario));
    }
    let comp = on(topic::COMPLIANCE);
    if !comp.is_empty() {
        out.push(compliance_figure(&comp, scenario));
    }
    let cl = on(topic::CLEARANCE);
    if cl.iter().any(|(_, c)| !arr(&c["obstacles"]).is_empty()) {
        out.push(clearance_figure(&cl, scenario));
    }
    let cups = on(topic::CUPS);
    if !cups.is_empty() {
        out.push(cup_figure(&cups, scenario));
    }
    if !moving.is_empty() {
        let tf = on(topic::TF);
        let scenes = on(topic::SCENE);
        let plans = on(topic::CUP_PATH);
        out.push(super::path::figure(
            &tf, &scenes, &plans, &cl, &moving, scenario,
        ));
    }
    Ok(out)
}

/// The limbs that moved, the one whose worm joints travelled furthest first: every limb
/// whose joints travelled at least [`MOVING_SHARE`] of that (two swings of a climb).
fn moving_limbs(joints: &[(f64, &Value)]) -> Vec<String> {
    let Some(first) = joints.first().map(|j| j.1) else {
        return Vec::new();
    };
    let names: Vec<&str> = arr(&first["name"])
        .iter()
        .filter_map(|n| n.as_str())
        .collect();
    let mut travel: BTreeMap<String, f64> = BTreeMap::new();
    for (i, n) in names.iter().enumerate() {
        let Some(l) = n
            .strip_suffix("_hip_yaw")
            .or(n.strip_suffix("_hip_pitch"))
            .or(n.strip_suffix("_knee"))
        else {
            continue;
        };
        let (lo, hi) =
            joints
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), (_, j)| {
                    let q = f(&j["position"][i]);
                    (lo.min(q), hi.max(q))
                });
        *travel.entry(l.to_string()).or_default() += hi - lo;
    }
    let mut limbs: Vec<(String, f64)> = travel.into_iter().collect();
    limbs.sort_by(|a, b| b.1.total_cmp(&a.1));
    let most = limbs.first().map_or(0.0, |l| l.1);
    limbs
        .into_iter()
        .filter(|l| l.1 >= MOVING_SHARE * most)
        .map(|l| l.0)
        .collect()
}

/// A limb moved if its joints travelled this share of the furthest-travelled limb's.
const MOVING_SHARE: f64 = 0.25;

/// deg: the least span of a joint plot (a joint that held still is a flat line).
const MIN_JOINT_SPAN: f64 = 1.0;

fn joint_figure(joints: &[(f64, &Value)], limb: &str, scenario: &str) -> Figure {
    let names: Vec<String> = arr(&joints[0].1["name"])
        .iter()
        .filter_map(|n| n.as_str().map(str::to_string))
        .collect();
    let mut panels = Vec::new();
    for (k, (joint, what)) in [
        ("hip_yaw", "hip yaw (θ3)"),
        ("hip_pitch", "hip pitch (θ4/θ5)"),
        ("knee", "knee (θ6/θ7)"),
    ]
    .iter()
    .enumerate()
    {
        let Some(i) = names.iter().position(|n| *n == format!("{limb}_{joint}")) else {
            continue;
        };
        let series = |field: &str| -> Vec<(f64, f64)> {
            joints
                .iter()
                .map(|(t, j)| (*t, f(&j[field][i]).to_degrees()))
                .collect()
        };
        panels.push(Panel {
            title: format!("limb {limb} {what}"),
            x_label: "time (s)".into(),
            y_label: "angle (deg)".into(),
            min_span: MIN_JOINT_SPAN,
            series: vec![
                Series::new("measured", series("position"), Style::Line, k),
                Series::new(
                    "target (servo setpoint)",
                    series("target"),
                    Style::Dashed,
                    7,
                ),
            ],
            ..Panel::default()
        });
    }
    Figure {
        name: "joints".into(),
        title: format!(
            "{scenario}: the moving limb's joints and their targets (paper Figs. 3, 5, 7)"
        ),
        panels,
        columns: 1,
        panel_size: (900, 260),
    }
}

fn fitness_figure(gens: &[(f64, &Value)], scenario: &str) -> Figure {
    let pick = |field: &str| -> Vec<(f64, f64)> {
        gens.iter()
            .enumerate()
            .map(|(i, (_, g))| (i as f64, f(&g[field])))
            .collect()
    };
    let mut series = vec![
        Series::new("best", pick("best"), Style::Line, 1),
        Series::new("mean", pick("mean"), Style::Line, 0),
    ];
    // Where a new inner run (or planning phase) starts.
    let starts: Vec<(f64, f64)> = gens
        .iter()
        .enumerate()
        .filter(|(_, (_, g))| g["generation"].as_u64() == Some(0))
        .map(|(i, (_, g))| (i as f64, f(&g["best"])))
        .collect();
    if starts.len() > 1 {
        series.push(Series::new(
            "start of an inner run / phase",
            starts,
            Style::Points,
            3,
        ));
    }
    Figure {
        name: "fitness".into(),
        title: format!("{scenario}: GA fitness per generation (paper Fig. 9)"),
        panels: vec![Panel {
            title: "fitness = C_max − Σ w_i·f_i".into(),
            x_label: "generation (all inner runs in order)".into(),
            y_label: "fitness".into(),
            series,
            ..Panel::default()
        }],
        columns: 1,
        panel_size: (900, 420),
    }
}

fn compliance_figure(comp: &[(f64, &Value)], scenario: &str) -> Figure {
    let col = |field: &str, k: usize, scale: f64| -> Vec<(f64, f64)> {
        comp.iter()
            .map(|(t, c)| (*t, f(&c[field][k]) * scale))
            .collect()
    };
    let torques = (0..3)
        .map(|k| {
            Series::new(
                ["T1 shank", "T2 thigh", "T3 coxa"][k],
                col("torque", k, 1.0),
                Style::Line,
                k,
            )
        })
        .collect();
    let dtheta = (0..5)
        .map(|k| {
            Series::new(
                format!("Δθ{}", k + 3),
                col("dtheta", k, 1.0),
                Style::Line,
                k,
            )
        })
        .collect();
    let mut rules: BTreeMap<String, Vec<(f64, f64)>> = BTreeMap::new();
    for (t, c) in comp {
        for r in arr(&c["fired"]) {
            let name = r["rule"].as_str().unwrap_or("?").to_string();
            rules.entry(name).or_default().push((*t, f(&r["strength"])));
        }
    }
    let rules = rules
        .into_iter()
        .enumerate()
        .map(|(i, (name, pts))| Series::new(name, pts, Style::Points, i))
        .collect();
    Figure {
        name: "compliance".into(),
        title: format!("{scenario}: the second grade, virtual compliance (paper Figs. 13–15)"),
        panels: vec![
            Panel {
                title: "virtual bar torques T = F·h (eqs. 13–14)".into(),
                x_label: "time (s)".into(),
                y_label: "torque (1/mm)".into(),
                series: torques,
                ..Panel::default()
            },
            Panel {
                title: "fired rules (eq. 16): firing strength".into(),
                x_label: "time (s)".into(),
                y_label: "strength (0–1)".into(),
                series: rules,
                y_include: Some((0.0, 1.0)),
                ..Panel::default()
            },
            Panel {
                title: "defuzzified joint corrections Δθ3…Δθ7".into(),
                x_label: "time (s)".into(),
                y_label: "Δθ (deg per control tick)".into(),
                series: dtheta,
                ..Panel::default()
            },
        ],
        columns: 1,
        panel_size: (900, 280),
    }
}

fn clearance_figure(cl: &[(f64, &Value)], scenario: &str) -> Figure {
    let mut per: BTreeMap<String, Vec<(f64, f64)>> = BTreeMap::new();
    for (t, c) in cl {
        for o in arr(&c["obstacles"]) {
            let name = o["obstacle"].as_str().unwrap_or("?").to_string();
            per.entry(name)
                .or_default()
                .push((*t, f(&o["distance"]) * 1e3));
        }
    }
    let criterion = cl.iter().find_map(|(_, c)| c["criterion"].as_f64());
    let min = cl
        .iter()
        .filter_map(|(_, c)| c["min_distance"].as_f64())
        .fold(f64::INFINITY, f64::min);
    Figure {
        name: "clearance".into(),
        title: format!(
            "{scenario}: robot–obstacle clearance (smallest {:.1} mm)",
            min * 1e3
        ),
        panels: vec![Panel {
            title: "distance from the nearest link to each obstacle".into(),
            x_label: "time (s)".into(),
            y_label: "clearance (mm)".into(),
            series: per
                .into_iter()
                .enumerate()
                .map(|(i, (n, p))| Series::new(n, p, Style::Line, i))
                .collect(),
            hlines: criterion
                .map(|c| HLine {
                    label: format!("criterion min_clearance {:.0} mm", c * 1e3),
                    y: c * 1e3,
                })
                .into_iter()
                .collect(),
            y_include: Some((0.0, 0.0)),
            ..Panel::default()
        }],
        columns: 1,
        panel_size: (900, 420),
    }
}

fn cup_figure(cups: &[(f64, &Value)], scenario: &str) -> Figure {
    let limbs: Vec<String> = arr(&cups[0].1["cups"])
        .iter()
        .map(|c| c["limb"].as_str().unwrap_or("?").to_string())
        .collect();
    let first = &cups[0].1["cups"][0];
    let mut panels = Vec::new();
    for (field, limit, what, unit) in [
        ("pull", "pull_limit", "pull-off force", "N"),
        ("shear", "shear_limit", "shear force", "N"),
        ("peel", "peel_limit", "peel moment", "N·m"),
    ] {
        let series = limbs
            .iter()
            .enumerate()
            .map(|(k, l)| {
                // Only while the cup holds (a free cup carries no load).
                let pts = cups
                    .iter()
                    .filter(|(_, c)| c["cups"][k]["state"] == "Attached")
                    .map(|(t, c)| (*t, f(&c["cups"][k][field])))
                    .collect();
                Series::new(format!("cup {l}"), pts, Style::Points, k)
            })
            .collect();
        panels.push(Panel {
            title: format!("{what} while held, against its limit"),
            x_label: "time (s)".into(),
            y_label: format!("{field} ({unit})"),
            series,
            hlines: vec![HLine {
                label: format!("limit {} {unit}", f(&first[limit])),
                y: f(&first[limit]),
            }],
            y_include: Some((0.0, 0.0)),
            ..Panel::default()
        });
    }
    Figure {
        name: "cups".into(),
        title: format!("{scenario}: suction-cup loads (mean over the load window)"),
        panels,
        columns: 1,
        panel_size: (900, 260),
    }
}
