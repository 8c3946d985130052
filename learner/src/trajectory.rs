//! Rebuilding per-env trajectories from an epoch's segments.
//!
//! Segments are self-describing (actor, env, episode, segment index), so the learner
//! orders them and joins consecutive segments of one episode into one piece. A missing
//! segment (dropped as malformed) splits the piece: the part before the gap bootstraps
//! from its own last `next_obs`, so nothing is joined across a hole.

use std::collections::BTreeMap;

use praxis_proto::frame::{SUCCESS, Segment};

/// Consecutive steps of one episode of one env, under one policy version.
///
/// # Shapes
/// `obs`: `[T, obs_dim]`, `actions`: `[T, act_dim]`, `log_probs`, `rewards`: `[T]`,
/// `bootstrap_obs`: `[obs_dim]` when the piece ends in a truncation or an epoch cut,
/// `None` when it ends in a termination (the value after it is 0).
#[derive(Debug, Clone, PartialEq)]
pub struct Piece {
    pub actor_id: u32,
    pub env_id: u32,
    pub episode_id: u64,
    pub obs: Vec<f32>,
    pub actions: Vec<f32>,
    pub log_probs: Vec<f32>,
    pub rewards: Vec<f32>,
    pub bootstrap_obs: Option<Vec<f32>>,
}

impl Piece {
    pub fn steps(&self) -> usize {
        self.rewards.len()
    }
}

/// An episode that ended within the epoch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeEnd {
    pub actor_id: u32,
    pub env_id: u32,
    pub episode_id: u64,
    pub success: bool,
}

/// Consecutive segments of one episode of one env (a piece kept in its segments: the
/// skill-based algorithms need the skill boundaries).
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentGroup {
    pub segments: Vec<Segment>,
}

impl SegmentGroup {
    /// `next_obs` of the last segment when the group ends in a truncation, an epoch cut or
    /// a gap; `None` after a termination.
    pub fn bootstrap_obs(&self) -> Option<&[f32]> {
        let last = self.segments.last()?;
        if last.terminated() { None } else { Some(&last.next_obs) }
    }
    pub fn steps(&self) -> usize {
        self.segments.iter().map(Segment::steps).sum()
    }
}

/// Orders `segments` by (actor, env, episode, segment index) and groups runs of
/// consecutive indexes. Also returns the episodes that ended.
pub fn group(mut segments: Vec<Segment>) -> (Vec<SegmentGroup>, Vec<EpisodeEnd>) {
    segments.sort_by_key(|s| (s.actor_id, s.env_id, s.episode_id, s.segment_index));
    let mut groups: Vec<SegmentGroup> = Vec::new();
    let mut ends = Vec::new();
    let mut previous: Option<(u32, u32, u64, u32, bool)> = None;
    for segment in segments {
        let key = (segment.actor_id, segment.env_id, segment.episode_id);
        let continues = matches!(previous, Some((a, e, ep, index, open))
            if (a, e, ep) == key && index + 1 == segment.segment_index && open);
        if segment.ends_episode() {
            ends.push(EpisodeEnd {
                actor_id: segment.actor_id,
                env_id: segment.env_id,
                episode_id: segment.episode_id,
                success: segment.flags & SUCCESS != 0,
            });
        }
        previous = Some((key.0, key.1, key.2, segment.segment_index, !segment.ends_episode()));
        match groups.last_mut() {
            Some(group) if continues => group.segments.push(segment),
            _ => groups.push(SegmentGroup { segments: vec![segment] }),
        }
    }
    (groups, ends)
}

/// Orders `segments` by (actor, env, episode, segment index) and joins runs of
/// consecutive indexes into pieces. Also returns the episodes that ended.
pub fn rebuild(segments: Vec<Segment>) -> (Vec<Piece>, Vec<EpisodeEnd>) {
    let (groups, ends) = group(segments);
    let pieces = groups
        .into_iter()
        .map(|group| {
            let bootstrap_obs = group.bootstrap_obs().map(<[f32]>::to_vec);
            let mut segments = group.segments.into_iter();
            let first = segments.next().expect("a group should hold a segment");
            let mut piece = Piece {
                actor_id: first.actor_id,
                env_id: first.env_id,
                episode_id: first.episode_id,
                obs: first.obs,
                actions: first.actions,
                log_probs: first.log_probs,
                rewards: first.rewards,
                bootstrap_obs,
            };
            for segment in segments {
                piece.obs.extend_from_slice(&segment.obs);
                piece.actions.extend_from_slice(&segment.actions);
                piece.log_probs.extend_from_slice(&segment.log_probs);
                piece.rewards.extend_from_slice(&segment.rewards);
            }
            piece
        })
        .collect();
    (pieces, ends)
}

/// Running return and length of episodes that span epochs, keyed by (actor, env, episode).
#[derive(Debug, Default, Clone)]
pub struct EpisodeTracker {
    open: BTreeMap<(u32, u32, u64), (f64, u32)>,
}

/// Statistics of the episodes that ended in an epoch.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct EpisodeStats {
    pub episodes: u32,
    pub successes: u32,
    pub return_sum: f64,
    pub length_sum: f64,
}

impl EpisodeStats {
    pub fn success_rate(&self) -> f64 {
        if self.episodes == 0 { 0.0 } else { f64::from(self.successes) / f64::from(self.episodes) }
    }
    pub fn mean_return(&self) -> f64 {
        if self.episodes == 0 { 0.0 } else { self.return_sum / f64::from(self.episodes) }
    }
    pub fn mean_length(&self) -> f64 {
        if self.episodes == 0 { 0.0 } else { self.length_sum / f64::from(self.episodes) }
    }
}

impl EpisodeTracker {
    /// Adds the epoch's pieces and closes the episodes that ended.
    pub fn add_epoch(&mut self, pieces: &[Piece], ends: &[EpisodeEnd]) -> EpisodeStats {
        for piece in pieces {
            let entry = self.open.entry((piece.actor_id, piece.env_id, piece.episode_id)).or_insert((0.0, 0));
            entry.0 += piece.rewards.iter().map(|&r| f64::from(r)).sum::<f64>();
            entry.1 += piece.steps() as u32;
        }
        self.close(ends)
    }

    /// Adds the epoch's segment groups and closes the episodes that ended.
    pub fn add_groups(&mut self, groups: &[SegmentGroup], ends: &[EpisodeEnd]) -> EpisodeStats {
        for group in groups {
            let first = &group.segments[0];
            let entry = self.open.entry((first.actor_id, first.env_id, first.episode_id)).or_insert((0.0, 0));
            for segment in &group.segments {
                entry.0 += segment.rewards.iter().map(|&r| f64::from(r)).sum::<f64>();
                entry.1 += segment.steps() as u32;
            }
        }
        self.close(ends)
    }

    fn close(&mut self, ends: &[EpisodeEnd]) -> EpisodeStats {
        let mut stats = EpisodeStats::default();
        for end in ends {
            if let Some((ret, len)) = self.open.remove(&(end.actor_id, end.env_id, end.episode_id)) {
                stats.episodes += 1;
                stats.successes += u32::from(end.success);
                stats.return_sum += ret;
                stats.length_sum += f64::from(len);
            }
        }
        stats
    }

    /// Forgets the open episodes of an actor that is gone.
    pub fn forget_actor(&mut self, actor_id: u32) {
        self.open.retain(|&(a, _, _), _| a != actor_id);
    }

    /// The open episodes, for a checkpoint (`episodes.json`).
    pub fn to_json(&self) -> Vec<u8> {
        let open: Vec<OpenEpisode> = self
            .open
            .iter()
            .map(|(&(actor_id, env_id, episode_id), &(return_sum, length))| OpenEpisode {
                actor_id,
                env_id,
                episode_id,
                return_sum,
                length,
            })
            .collect();
        serde_json::to_vec_pretty(&open).expect("open episodes serialise")
    }

    /// The open episodes a checkpoint kept, for a resumed fleet of `actors`: their ids keep
    /// the counter and lose the incarnation (resumed actors start at incarnation 0 and
    /// number their restored episodes the same way), episodes of actors beyond the fleet
    /// are dropped. Every value is checked; an error names the entry and the field.
    pub fn from_json(bytes: &[u8], actors: u32, path: &std::path::Path) -> Result<Self, crate::error::AlgoError> {
        let open: Vec<OpenEpisode> = serde_json::from_slice(bytes).map_err(|e| crate::error::AlgoError::checkpoint(path, e))?;
        let mut tracker = Self::default();
        for (i, e) in open.into_iter().enumerate() {
            if !e.return_sum.is_finite() {
                return Err(crate::error::AlgoError::checkpoint(path, format!("[{i}].return_sum = {} is not finite", e.return_sum)));
            }
            if e.actor_id < actors {
                tracker.open.insert((e.actor_id, e.env_id, praxis_proto::ids::episode::counter(e.episode_id)), (e.return_sum, e.length));
            }
        }
        Ok(tracker)
    }
}

/// An open episode as `episodes.json` keeps it.
#[derive(Debug, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct OpenEpisode {
    actor_id: u32,
    env_id: u32,
    episode_id: u64,
    return_sum: f64,
    length: u32,
}

#[cfg(test)]
mod tests {
    use super::*;
    use praxis_proto::frame::{EPOCH_CUT, TERMINATED, TRUNCATED};
    use std::path::Path;

    fn segment(env_id: u32, episode_id: u64, segment_index: u32, steps: usize, flags: u16) -> Segment {
        let base = (episode_id * 100 + u64::from(segment_index) * 10) as f32;
        Segment {
            policy_version: 1,
            actor_id: 0,
            env_id,
            episode_id,
            segment_index,
            flags,
            obs: (0..steps).map(|i| base + i as f32).collect(),
            actions: vec![0.0; steps],
            log_probs: vec![0.0; steps],
            rewards: (0..steps).map(|i| if flags & TERMINATED != 0 && i + 1 == steps { 1.0 } else { 0.0 }).collect(),
            aux: Vec::new(),
            next_obs: vec![base + steps as f32],
        }
    }

    #[test]
    fn open_episodes_survive_a_checkpoint_rebased_to_incarnation_zero() {
        let mut tracker = EpisodeTracker::default();
        tracker.open.insert((0, 1, 5), (0.0, 17));
        tracker.open.insert((1, 0, 2 << 40 | 9), (1.5, 3));
        tracker.open.insert((3, 0, 4), (0.0, 8));
        let back = EpisodeTracker::from_json(&tracker.to_json(), 2, Path::new("episodes.json")).unwrap();
        let expected: BTreeMap<_, _> = [((0, 1, 5), (0.0, 17)), ((1, 0, 9), (1.5, 3))].into_iter().collect();
        assert_eq!(back.open, expected, "ids lose their incarnation; actor 3 is beyond a fleet of 2");
        let bad = br#"[{"actor_id":0,"env_id":0,"episode_id":1,"return_sum":1e999,"length":2}]"#;
        assert!(EpisodeTracker::from_json(bad, 2, Path::new("episodes.json")).is_err());
        let negative = br#"[{"actor_id":0,"env_id":0,"episode_id":1,"return_sum":0,"length":-2}]"#;
        let error = EpisodeTracker::from_json(negative, 2, Path::new("ckpt/episodes.json")).unwrap_err().to_string();
        assert!(error.contains("ckpt/episodes.json") && error.contains("-2"), "{error}");
    }

    #[test]
    fn consecutive_segments_join_in_order_and_gaps_split() {
        let segments = vec![
            segment(0, 0, 1, 2, TERMINATED | SUCCESS),
            segment(1, 3, 0, 3, 0),
            segment(0, 0, 0, 2, 0),
            segment(1, 3, 2, 1, EPOCH_CUT), // index 1 is missing
            segment(0, 1, 0, 2, TRUNCATED),
        ];
        let (pieces, ends) = rebuild(segments);
        assert_eq!(pieces.len(), 4);
        assert_eq!(pieces[0].obs, vec![0.0, 1.0, 10.0, 11.0]);
        assert_eq!(pieces[0].bootstrap_obs, None, "a termination does not bootstrap");
        assert_eq!(pieces[1].obs, vec![100.0, 101.0]);
        assert_eq!(pieces[1].bootstrap_obs, Some(vec![102.0]), "a time limit bootstraps");
        assert_eq!(pieces[2].obs, vec![300.0, 301.0, 302.0]);
        assert_eq!(pieces[2].bootstrap_obs, Some(vec![303.0]), "a gap bootstraps from the segment's own next_obs");
        assert_eq!(pieces[3].obs, vec![320.0]);
        assert_eq!(pieces[3].bootstrap_obs, Some(vec![321.0]), "an epoch cut bootstraps from the observation after its last step");
        assert_eq!(ends.len(), 2);
        assert!(ends[0].success && !ends[1].success);
    }

    #[test]
    fn episodes_spanning_epochs_are_counted_once() {
        let mut tracker = EpisodeTracker::default();
        let (pieces, ends) = rebuild(vec![segment(0, 0, 0, 4, EPOCH_CUT)]);
        assert_eq!(tracker.add_epoch(&pieces, &ends).episodes, 0);
        let (pieces, ends) = rebuild(vec![segment(0, 0, 1, 3, TERMINATED | SUCCESS)]);
        let stats = tracker.add_epoch(&pieces, &ends);
        assert_eq!(stats, EpisodeStats { episodes: 1, successes: 1, return_sum: 1.0, length_sum: 7.0 });
        assert_eq!(stats.success_rate(), 1.0);
    }
}
