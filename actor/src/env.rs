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

/// The outcome of one env step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutcome {
    /// Sparse reward in {0, 1}.
    pub reward: f32,
    /// The success condition holds: the episode ends without bootstrapping.
    pub terminated: bool,
    /// The time limit was hit: the episode ends, the value is bootstrapped.
    pub truncated: bool,
}

/// A task instance the actor steps.
pub trait Env {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn invalid_actions_are_named() {
        assert_eq!(validate_action(&[0.0; 3], 4), Err(ActionError::Length { got: 3, expected: 4 }));
        assert!(matches!(validate_action(&[0.0, f32::NAN, 0.0, 0.0], 4), Err(ActionError::NonFinite { index: 1, .. })));
        assert!(matches!(validate_action(&[0.0, 0.0, 0.0, f32::NEG_INFINITY], 4), Err(ActionError::NonFinite { index: 3, .. })));
        assert_eq!(validate_action(&[2.0, -3.0, 0.0, 1.0], 4), Ok(()));
    }
}
