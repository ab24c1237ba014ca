//! The loop's steps as MCAP messages: [`Recorder`] for [`LogWriter`].
//!
//! Per step, in this order and at the observation's simulated time: the frame and scalars
//! the runtime was given, its decision, then the reward and pose the simulator returned.

use super::{EpisodeEnd, Recorder, StepView};
use crate::mcap_log::read::Msg;
use crate::mcap_log::schema::{DecisionMsg, EpisodeMsg, PoseMsg, RewardMsg, ScalarsMsg};
use crate::mcap_log::{LogError, LogWriter};

impl Recorder for LogWriter {
    type Error = LogError;

    fn episode_start(
        &mut self,
        log_time: u64,
        episode: u32,
        route: &str,
        seed: u64,
    ) -> Result<(), LogError> {
        let m = EpisodeMsg {
            episode,
            event: "start".into(),
            route: route.into(),
            seed,
            steps: None,
            termination: None,
            episode_return: None,
        };
        self.write(log_time, &Msg::Episode(m))
    }

    fn step(&mut self, s: &StepView<'_>) -> Result<(), LogError> {
        let (e, i, t) = (s.episode, s.index, s.log_time);
        self.write_frame(t, e, i, s.frame)?;
        self.write(t, &Msg::Scalars(ScalarsMsg::new(e, i, s.scalars)))?;
        let d = DecisionMsg::new(e, i, s.decision, s.compute_ns);
        self.write(t, &Msg::Decision(d))?;
        let r = &s.step.reward;
        self.write(
            t,
            &Msg::Reward(RewardMsg {
                episode: e,
                index: i,
                lane: r.lane,
                heading: r.heading,
                speed: r.speed,
                lane_invasion: r.lane_invasion,
                goal_progress: r.goal_progress,
                goal_bonus: r.goal_bonus,
                overridden: r.overridden,
                total: r.total,
                termination: s.ending.map(str::to_string),
            }),
        )?;
        let info = &s.step.info;
        self.write(
            t,
            &Msg::Pose(PoseMsg {
                episode: e,
                index: i,
                x: info.pose.x,
                y: info.pose.y,
                yaw: info.pose.yaw,
                speed_kmh: info.speed_kmh,
                lane_offset_m: info.lane_offset_m,
                heading_err_rad: info.heading_err_rad,
                distance_to_goal_m: info.distance_to_goal_m,
            }),
        )
    }

    fn episode_end(&mut self, e: &EpisodeEnd, route: &str, seed: u64) -> Result<(), LogError> {
        let m = EpisodeMsg {
            episode: e.episode,
            event: "end".into(),
            route: route.into(),
            seed,
            steps: Some(e.steps),
            termination: Some(e.ending.clone()),
            episode_return: Some(e.episode_return),
        };
        self.write(e.log_time, &Msg::Episode(m))?;
        // A crash after this loses nothing of the episodes so far.
        self.end_chunk()
    }
}
