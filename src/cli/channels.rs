//! The book's channel reference (`docs/reference/channels.md`, `trilimb docs channels`):
//! every channel of a log with its schema, the fields read from the protobuf
//! `FileDescriptorSet` the recorder writes into the log (the SDK's `Encode::get_schema`).
//! `tests/book.rs` checks the page against the code and the topics against a real log.

use crate::record::messages::{
    Clearance, Compliance, Cups, JointStates, Objective, PlannerProgress, RobotDescription, Verdict,
};
use crate::record::topic;
use foxglove::messages::{FrameTransforms, Log, PosesInFrame, SceneUpdate};
use foxglove::{Encode, Schema};
use prost_reflect::{DescriptorPool, Kind, MessageDescriptor};
use std::fmt::Write as _;

/// One channel: its topic, its schema and what it carries.
struct Channel {
    topic: &'static str,
    schema: fn() -> Option<Schema>,
    what: &'static str,
}

fn of<T: Encode>() -> fn() -> Option<Schema> {
    T::get_schema
}

/// Every channel a run can write, in the order of `record::topic`.
fn channels() -> Vec<Channel> {
    vec![
        Channel { topic: topic::TF, schema: of::<FrameTransforms>(), what: "world → `base_link`, every joint's parent → child, and world → `obstacle/<name>` for each obstacle in the world, each control tick." },
        Channel { topic: topic::SCENE, schema: of::<SceneUpdate>(), what: "The whole scene in every message: a delete-all, then floor, wall, every link's collision shapes frame-locked to the link, every obstacle frame-locked to its own frame, each cup in its state's colour (grey free, yellow armed or attaching, green attached, red lost), the last planned cup path as a line. Sent at the start, whenever a cup's state, the set of obstacles or the planned path changes, and once a simulated second, so any seek shows the whole scene." },
        Channel { topic: topic::ROBOT_DESCRIPTION, schema: of::<RobotDescription>(), what: "The URDF, once." },
        Channel { topic: topic::EVENTS, schema: of::<Log>(), what: "Every run event (obstacle spawned, perceived, vanished; cup attaching, attached, released, lost with the load; brakes, stalls, disturbances, cup strikes; task and planner phases), failed criteria, the verdict." },
        Channel { topic: topic::JOINT_STATES, schema: of::<JointStates>(), what: "Name, position, velocity, target and torque of every joint, each control tick." },
        Channel { topic: topic::CUPS, schema: of::<Cups>(), what: "Each cup's state, its pull, shear and peel load (the mean over the sidecar's `cup.load_window`) against its limits, the force pressing it on." },
        Channel { topic: topic::CLEARANCE, schema: of::<Clearance>(), what: "The smallest robot–obstacle distance with its link and obstacle, the distance to each obstacle in the world, and the scenario's `min_clearance`." },
        Channel { topic: topic::PLAN, schema: of::<PosesInFrame>(), what: "The body pose the plan intends." },
        Channel { topic: topic::CUP_PATH, schema: of::<PosesInFrame>(), what: "Each newly planned cup path." },
        Channel { topic: topic::PLANNER, schema: of::<PlannerProgress>(), what: "GA planners: per generation the best, mean and worst fitness, Pc, Pm, the variable-structure rules that acted, the phase (two-grade: the first grade's inner run)." },
        Channel { topic: topic::PLANNING_CALLS, schema: of::<crate::record::messages::PlanningCall>(), what: "The planning clock: every planner call that did work, at its start time: which call (solve, next, swing), the simulated seconds it was charged, the CPU seconds it took on the machine that ran the bench, and its counted work (forward kinematics, leg IK, checks, distance queries, point projections, fuzzy inferences, GA candidate evaluations)." },
        Channel { topic: topic::COMPLIANCE, schema: of::<Compliance>(), what: "Two-grade, second grade on: bar torques T1–T3, forces F1–F3, fired rules and strengths, Δθ3…Δθ7, joint corrections, each control tick." },
        Channel { topic: topic::OBJECTIVE, schema: of::<Objective>(), what: "Two-grade: each objective configuration (body pose, joints, the terms of eq. 12)." },
        Channel { topic: topic::RUNNING_VERDICT, schema: of::<Verdict>(), what: "The verdict as it stands (every criterion with its value so far, status first), once per simulated second from t = 0, ending with the final verdict: what a layout's verdict panel shows while a run plays." },
        Channel { topic: topic::VERDICT, schema: of::<Verdict>(), what: "Once, at the end: the status and every criterion with its measured value." },
    ]
}

/// The channel reference as Markdown.
pub fn page() -> String {
    let mut s = format!(
        "{}\n\n# Log channels\n\n\
         Every run is one MCAP file (zstd-compressed chunks, with summary, statistics and \
         indexes). Every channel is protobuf: Foxglove's well-known schemas where one fits, \
         trilimb's own (from `src/record/messages.rs`) for the rest. Times are simulated \
         time; log time = publish time = the message's timestamp. A channel appears in a \
         file once it has a message (a scripted run has no `/planner`). Units, from the doc \
         comments of `src/record/messages.rs`: distances m, joint angles rad, cup loads N \
         (`pull`, `shear`, `press`) and N·m (`peel`), the compliance's bar torques 1/mm and \
         forces 1/mm², its Δθ degrees per control tick.\n\n\
         | topic | schema | what |\n|---|---|---|\n",
        super::reference::GENERATED
    );
    let list = channels();
    for c in &list {
        let name = (c.schema)().map_or_else(|| "(none)".into(), |x| x.name);
        let _ = writeln!(s, "| `{}` | `{name}` | {} |", c.topic, c.what);
    }
    s.push_str(
        "\n## Schemas\n\nThe fields as the schema in the log declares them (`repeated`: a list).\n",
    );
    let mut done = Vec::new();
    for c in &list {
        let Some(schema) = (c.schema)() else { continue };
        if done.contains(&schema.name) {
            continue;
        }
        done.push(schema.name.clone());
        schema_section(&mut s, &schema);
    }
    s
}

/// The topics and schema names, for tests.
pub fn topics() -> Vec<(&'static str, String)> {
    channels()
        .iter()
        .map(|c| (c.topic, (c.schema)().map_or_else(String::new, |x| x.name)))
        .collect()
}

fn schema_section(s: &mut String, schema: &Schema) {
    let _ = write!(s, "\n### `{}`\n\n", schema.name);
    let Ok(pool) = DescriptorPool::decode(schema.data.as_ref()) else {
        s.push_str("(the schema does not decode)\n");
        return;
    };
    let Some(top) = pool.get_message_by_name(&schema.name) else {
        return;
    };
    if schema.name.starts_with("foxglove.") {
        let _ = writeln!(
            s,
            "Foxglove's well-known schema (<https://docs.foxglove.dev/docs/sdk/schemas>); its top-level fields:\n"
        );
        fields(s, &top);
        return;
    }
    // Our own: the message and every message it uses from its own package.
    let package = top.package_name().to_string();
    let mut all: Vec<MessageDescriptor> = pool
        .all_messages()
        .filter(|m| m.package_name() == package)
        .collect();
    all.sort_by_key(|m| (m.full_name() != top.full_name(), m.full_name().to_string()));
    for m in all {
        if m.full_name() != top.full_name() {
            let _ = write!(s, "\n`{}`:\n\n", m.full_name());
        }
        fields(s, &m);
    }
}

fn fields(s: &mut String, m: &MessageDescriptor) {
    s.push_str("| field | type |\n|---|---|\n");
    for f in m.fields() {
        let ty = match f.kind() {
            Kind::Message(x) => format!("`{}`", x.full_name()),
            Kind::Enum(e) => format!(
                "enum `{}` ({})",
                e.full_name(),
                e.values()
                    .map(|v| v.name().to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            k => format!("{k:?}").to_lowercase(),
        };
        let rep = if f.is_list() { "repeated " } else { "" };
        let _ = writeln!(s, "| `{}` | {rep}{ty} |", f.name());
    }
}
