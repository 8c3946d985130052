//! What passes between an expert that labels the states a policy visits and that policy
//! (DAgger): the scripted controllers of `praxis-actor` run episodes with a policy the
//! learner's pretraining trains, and neither crate needs the other for it.

/// Where a row of the observations an expert hands its policy comes from: the episode
/// (0-based, in start order) and the step within it, so a policy with a state per episode
/// (a skill policy choosing z every H steps) can keep it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RowOf {
    pub episode: usize,
    pub step: usize,
}

/// The policy an expert runs: raw observations `[n, obs_dim]` and where each row comes
/// from → actions `[n, act_dim]`.
pub type RolloutPolicy<'a> = dyn FnMut(&[f32], &[RowOf]) -> Vec<f32> + 'a;

/// Episodes a policy drove while the expert said what it would have done: every visited
/// state with the expert's label (DAgger: Ross, Gordon & Bagnell 2011).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Labelled {
    /// `[steps, obs_dim]`, the raw observation before each executed action.
    pub obs: Vec<f32>,
    /// `[steps, act_dim]`, the expert's noise-free action for each of them.
    pub labels: Vec<f32>,
    /// `[steps]`: which episode (0-based, in start order) each row belongs to. The
    /// episodes run side by side, so their rows interleave; one episode's rows are in step
    /// order.
    pub episode_of_row: Vec<u32>,
    pub episodes: usize,
    /// Episodes that reached the goal.
    pub successes: usize,
}
