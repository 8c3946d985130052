//! What every task offers the rollout loop, and the validation at its boundary.

use thiserror::Error;

/// A rejected action (nothing of it reached the physics), or a simulation that broke.
#[derive(Debug, Error, PartialEq)]
pub enum ActionError {
    #[error("action has {got} values, the task takes {expected}")]
    Length { got: usize, expected: usize },
    #[error("action[{index}] = {value} is not finite")]
    NonFinite { index: usize, value: f32 },
    /// rapier quarantined bodies that went non-finite; the episode cannot go on.
    #[error("physics: {0}")]
    Physics(String),
}

/// Checks length and finiteness; values outside [−1, 1] are valid and clipped by the task.
pub fn validate_action(action: &[f32], expected: usize) -> Result<(), ActionError> {
    if action.len() != expected {
        return Err(ActionError::Length { got: action.len(), expected });
    }
    if let Some((index, &value)) = action.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(ActionError::NonFinite { index, value });
    }
    Ok(())
}

/// Why an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EpisodeEnd {
    /// The task's success condition holds: the episode ends without bootstrapping.
    Success,
    /// The task's failure condition holds (a fall): the episode ends without bootstrapping.
    Failure,
    /// The task has nothing left to do, neither success nor failure (Gather's last object
    /// collected): the episode ends without bootstrapping.
    Finished,
    /// The time limit was hit: the episode ends, the value is bootstrapped.
    TimeLimit,
}

/// The outcome of one env step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutcome {
    /// The step's reward, within the run's `EnvConfig::reward_range` of its task.
    pub reward: f32,
    /// Why the episode ended with this step; `None` while it goes on.
    pub end: Option<EpisodeEnd>,
}

impl StepOutcome {
    /// A step of a success-shaped task: reward 1 and the end on success, else reward 0 and
    /// the time limit after `max_steps`.
    pub fn sparse(success: bool, steps: u32, max_steps: u32) -> Self {
        let end = if success {
            Some(EpisodeEnd::Success)
        } else if steps >= max_steps {
            Some(EpisodeEnd::TimeLimit)
        } else {
            None
        };
        Self { reward: if success { 1.0 } else { 0.0 }, end }
    }

    /// The episode ended by the task's own condition (not the time limit).
    pub fn terminated(&self) -> bool {
        matches!(self.end, Some(EpisodeEnd::Success | EpisodeEnd::Failure | EpisodeEnd::Finished))
    }

    /// The episode hit its time limit.
    pub fn truncated(&self) -> bool {
        self.end == Some(EpisodeEnd::TimeLimit)
    }

    pub fn success(&self) -> bool {
        self.end == Some(EpisodeEnd::Success)
    }

    /// The episode ended with this step, for any reason.
    pub fn ended(&self) -> bool {
        self.end.is_some()
    }

    /// The rollout-frame flags of a segment this step ends.
    pub fn frame_flags(&self) -> u16 {
        use praxis_proto::frame::{SUCCESS, TERMINATED, TRUNCATED};
        match self.end {
            Some(EpisodeEnd::Success) => TERMINATED | SUCCESS,
            Some(EpisodeEnd::Failure | EpisodeEnd::Finished) => TERMINATED,
            Some(EpisodeEnd::TimeLimit) => TRUNCATED,
            None => 0,
        }
    }
}

/// A task instance the actor steps. Send, so a batch of envs steps on several threads
/// (the Python vector env's).
pub trait Env: Send {
    fn obs_dim(&self) -> usize;
    fn act_dim(&self) -> usize;
    /// Starts a new episode; the observation is written to `obs` (`[obs_dim]`).
    fn reset(&mut self, obs: &mut [f32]);
    /// Applies `action` for one env step; the next observation is written to `obs`.
    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Result<StepOutcome, ActionError>;
    /// The state of the env's random stream. Read just before a `reset`, it is all a
    /// resume needs: a fresh env of the same task, variant and seed given it by
    /// [`Env::set_random_state`], reset and given the same actions, is the same env bit for
    /// bit (every reset builds the episode from the random draws alone).
    fn random_state(&self) -> u64;
    fn set_random_state(&mut self, state: u64);
}

/// An env whose every step holds its action for `times` steps of the env inside, as
/// rllab's `ActionRepeatingEnv` (rllab-finetuning's `action_repeating_env.py`): the
/// rewards summed, undiscounted, the observation the last one's, and the episode's end
/// where the inner episode ends (its own time limit counts the inner steps).
pub struct Repeat {
    pub inner: Box<dyn Env>,
    pub times: u32,
}

impl Env for Repeat {
    fn obs_dim(&self) -> usize {
        self.inner.obs_dim()
    }

    fn act_dim(&self) -> usize {
        self.inner.act_dim()
    }

    fn reset(&mut self, obs: &mut [f32]) {
        self.inner.reset(obs);
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Result<StepOutcome, ActionError> {
        let mut total = StepOutcome { reward: 0.0, end: None };
        for _ in 0..self.times.max(1) {
            let outcome = self.inner.step(action, obs)?;
            total = StepOutcome { reward: total.reward + outcome.reward, end: outcome.end };
            if outcome.ended() {
                break;
            }
        }
        Ok(total)
    }

    fn random_state(&self) -> u64 {
        self.inner.random_state()
    }

    fn set_random_state(&mut self, state: u64) {
        self.inner.set_random_state(state);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An env of 0.5 per step that ends after 7 steps, its observation the step count.
    struct Counter(u32);

    impl Env for Counter {
        fn obs_dim(&self) -> usize {
            1
        }
        fn act_dim(&self) -> usize {
            1
        }
        fn reset(&mut self, obs: &mut [f32]) {
            self.0 = 0;
            obs[0] = 0.0;
        }
        fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Result<StepOutcome, ActionError> {
            validate_action(action, 1)?;
            self.0 += 1;
            obs[0] = self.0 as f32;
            Ok(StepOutcome { reward: 0.5, end: (self.0 >= 7).then_some(EpisodeEnd::TimeLimit) })
        }
        fn random_state(&self) -> u64 {
            u64::from(self.0)
        }
        fn set_random_state(&mut self, state: u64) {
            self.0 = state as u32;
        }
    }

    #[test]
    fn a_repeated_action_sums_its_steps_and_stops_where_the_episode_ends() {
        let mut env = Repeat { inner: Box::new(Counter(0)), times: 3 };
        let mut obs = [9.0];
        env.reset(&mut obs);
        assert_eq!(env.step(&[0.1], &mut obs).unwrap(), StepOutcome { reward: 1.5, end: None });
        assert_eq!(obs, [3.0]);
        assert_eq!(env.step(&[0.1], &mut obs).unwrap(), StepOutcome { reward: 1.5, end: None });
        // The inner episode ends at its 7th step, the first of this repeat.
        assert_eq!(env.step(&[0.1], &mut obs).unwrap(), StepOutcome { reward: 0.5, end: Some(EpisodeEnd::TimeLimit) });
        assert_eq!(obs, [7.0]);
        assert!(matches!(env.step(&[f32::NAN], &mut obs), Err(ActionError::NonFinite { .. })), "the inner env validates");
    }

    #[test]
    fn invalid_actions_are_named() {
        assert_eq!(validate_action(&[0.0; 3], 4), Err(ActionError::Length { got: 3, expected: 4 }));
        assert!(matches!(validate_action(&[0.0, f32::NAN, 0.0, 0.0], 4), Err(ActionError::NonFinite { index: 1, .. })));
        assert!(matches!(validate_action(&[0.0, 0.0, 0.0, f32::NEG_INFINITY], 4), Err(ActionError::NonFinite { index: 3, .. })));
        assert_eq!(validate_action(&[2.0, -3.0, 0.0, 1.0], 4), Ok(()));
    }

    #[test]
    fn episode_ends_map_to_frame_flags() {
        use praxis_proto::frame::{SUCCESS, TERMINATED, TRUNCATED};
        let flags = |end| StepOutcome { reward: 0.0, end }.frame_flags();
        assert_eq!(flags(Some(EpisodeEnd::Success)), TERMINATED | SUCCESS);
        assert_eq!(flags(Some(EpisodeEnd::Failure)), TERMINATED);
        assert_eq!(flags(Some(EpisodeEnd::Finished)), TERMINATED);
        assert_eq!(flags(Some(EpisodeEnd::TimeLimit)), TRUNCATED);
        assert_eq!(flags(None), 0);
        assert_eq!(StepOutcome::sparse(true, 50, 50), StepOutcome { reward: 1.0, end: Some(EpisodeEnd::Success) });
        assert_eq!(StepOutcome::sparse(false, 50, 50), StepOutcome { reward: 0.0, end: Some(EpisodeEnd::TimeLimit) });
        assert_eq!(StepOutcome::sparse(false, 49, 50), StepOutcome { reward: 0.0, end: None });
    }
}
