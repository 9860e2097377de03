//! Latched channels of a live view: the last message of every channel that describes the
//! run's setup and state (robot description, scene, planned body pose and cup path, the
//! first grade's objective, the planner's last generation, the running verdict, the last
//! operator answer, the verdict) and every event so far, re-sent to each client when it
//! subscribes to the channel, to that client alone, with their own log times. A client
//! that joins at any time so draws the whole run; the file gets nothing twice.

use super::messages::{
    Objective, OperatorReply, PlannerProgress, RobotDescription, Verdict as VerdictMsg,
};
use foxglove::messages::{Log, PosesInFrame, SceneUpdate};
use foxglove::{Channel, ChannelId, Encode, PartialMetadata, SinkId};

/// The most events kept for late clients (after de-duplication a run has tens).
pub const MAX_EVENTS: usize = 10_000;

/// A message and its log time (ns).
type Last<T> = Option<(T, u64)>;

/// The last message of each latched channel.
#[derive(Default)]
pub struct Latch {
    pub robot_description: Last<RobotDescription>,
    pub scene: Last<SceneUpdate>,
    pub plan: Last<PosesInFrame>,
    pub cup_path: Last<PosesInFrame>,
    pub objective: Last<Objective>,
    pub planner: Last<PlannerProgress>,
    pub running: Last<VerdictMsg>,
    pub verdict: Last<VerdictMsg>,
    pub status: Last<OperatorReply>,
    pub events: Vec<(Log, u64)>,
}

/// Logs `msg` on `ch` at `ns` and keeps it as the channel's latched message.
pub fn log<T: Encode + Clone>(ch: &Channel<T>, last: Option<&mut Last<T>>, msg: &T, ns: u64) {
    ch.log_with_time(msg, ns);
    if let Some(l) = last {
        *l = Some((msg.clone(), ns));
    }
}

fn send<'a, T: Encode + 'a>(
    ch: &Channel<T>,
    msgs: impl IntoIterator<Item = &'a (T, u64)>,
    channel: ChannelId,
    sink: SinkId,
) {
    if ch.id() != channel {
        return;
    }
    for (m, ns) in msgs {
        ch.log_with_meta_to_sink(m, PartialMetadata::with_log_time(*ns), Some(sink));
    }
}

impl Latch {
    /// Keeps an event for late clients.
    pub fn event(&mut self, msg: &Log, ns: u64) {
        if self.events.len() < MAX_EVENTS {
            self.events.push((msg.clone(), ns));
        }
    }

    /// Re-sends what `channel` latched to the client of `sink` alone.
    pub(super) fn resend(&self, ch: &super::Channels, sink: SinkId, channel: ChannelId) {
        send(
            &ch.robot_description,
            &self.robot_description,
            channel,
            sink,
        );
        send(&ch.scene, &self.scene, channel, sink);
        send(&ch.plan, &self.plan, channel, sink);
        send(&ch.cup_path, &self.cup_path, channel, sink);
        send(&ch.objective, &self.objective, channel, sink);
        send(&ch.planner, &self.planner, channel, sink);
        send(&ch.running, &self.running, channel, sink);
        send(&ch.verdict, &self.verdict, channel, sink);
        send(&ch.events, &self.events, channel, sink);
        if let Some(op) = &ch.operator {
            send(&op.status, &self.status, channel, sink);
        }
    }
}
