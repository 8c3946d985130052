//! Behaviour cloning with DAgger rounds for `ppo_bc`, the skills' DAgger, and the skills'
//! success as a policy: everything that runs an expert's episodes.

use super::*;

/// An expert that can run a task's source episodes and label the states a policy visits
/// there, for DAgger (`praxis pretrain`'s is the scripted demonstration controller, joined
/// in the CLI: the learner does not depend on the actor).
pub trait BcExpert {
    /// Runs `episodes` source episodes of task `task` (an index into the dataset's task
    /// table), seeded by `seed`, in which each step executes, with probability `beta`, the
    /// expert's own action and otherwise `policy`'s (raw observations `[n, obs_dim]` and
    /// where each row comes from → actions `[n, act_dim]`). Returns the visited raw
    /// observations with the expert's labels and their episodes, and how many episodes
    /// succeeded.
    fn rollouts(
        &mut self,
        task: usize,
        episodes: usize,
        beta: f64,
        seed: u64,
        policy: &mut RolloutPolicy<'_>,
    ) -> Result<ExpertRollouts, PretrainError>;
}

/// Where each row of a batch [`BcExpert::rollouts`] hands its policy comes from.
pub use praxis_policy::expert::{RolloutPolicy, RowOf};

/// What [`BcExpert::rollouts`] returns: the visited raw observations `[steps, obs_dim]`,
/// the expert's labels `[steps, act_dim]`, the episodes and the successes.
pub use praxis_policy::expert::Labelled as ExpertRollouts;

/// The random stream of DAgger's episode seeds.
pub(super) const DAGGER_STREAM: u64 = 0x4441_4747;

/// The seed of the expert's episodes for `task` in DAgger round `round` of `stream`
/// ([`EVALUATION`]: the evaluation after the rounds).
pub(super) fn episodes_seed(config: &PretrainConfig, stream: u64, task: usize, round: u32) -> u64 {
    Rng::stream(config.seed, stream, (task as u64) << 32 | u64::from(round)).next_u64()
}

/// The "round" of the evaluation episodes in [`episodes_seed`].
pub(super) const EVALUATION: u32 = u32::MAX;

/// What [`behaviour_cloning`] makes: the `bc/<task>` sections (the clone of the
/// demonstrations alone, `ppo_bc`'s start) and, where DAgger ran, `bc_dagger/<task>`
/// (`ppo_bc_dagger`'s), with each one's held-out action MSE and, where an expert ran, its
/// success rate on fresh source episodes.
pub(super) struct Cloned {
    pub(super) sections: Vec<(String, Vec<u8>)>,
    pub(super) mse: BTreeMap<String, f64>,
    pub(super) success: BTreeMap<String, f64>,
    pub(super) dagger_mse: BTreeMap<String, f64>,
    pub(super) dagger_success: BTreeMap<String, f64>,
}

/// Behaviour cloning per task (maximum likelihood of a Gaussian policy), for `ppo_bc`:
/// `config.bc_steps` steps on the demonstrations, then, with an `expert`,
/// `config.dagger_rounds` rounds of DAgger (Ross, Gordon & Bagnell 2011) and an evaluation.
/// The demonstrations' controllers are phase machines whose phase the observation does not
/// show, so a policy cloned from them alone drifts into states they never visited and
/// succeeds in 5–25 % of block episodes; DAgger adds exactly those states, labelled.
#[allow(clippy::too_many_arguments)]
pub(super) fn behaviour_cloning(
    demos: &Demos<'_>,
    task_names: &[String],
    prepared: &Prepared,
    config: &PretrainConfig,
    rng: &mut Rng,
    device: &Device,
    mut expert: Option<&mut dyn BcExpert>,
    progress: &mut dyn FnMut(&str, u64, u64, f64),
) -> Result<Cloned, PretrainError> {
    let (od, ad) = (demos.obs_dim, demos.act_dim);
    let inner = device.clone().inner();
    let norm_obs = &prepared.norm_obs;
    // One numbering for every clone of the file, drawn apart from the skills' ("vae").
    let mut ids = nets::ParamIds::new("bc");
    let mut cloned = Cloned {
        sections: Vec::new(),
        mse: BTreeMap::new(),
        success: BTreeMap::new(),
        dagger_mse: BTreeMap::new(),
        dagger_success: BTreeMap::new(),
    };
    let rounds = if expert.is_some() { config.dagger_rounds } else { 0 };
    for (task_index, task) in task_names.iter().enumerate() {
        let of_task = |e: &usize| demos.task_id[*e] as usize == task_index;
        let episode_steps = |eps: Vec<usize>| -> Vec<usize> { eps.into_iter().flat_map(|e| episode_range(demos, e)).collect() };
        let train_t = episode_steps(prepared.train_eps.iter().copied().filter(of_task).collect());
        let val_t = episode_steps(prepared.val_eps.iter().copied().filter(of_task).collect());
        if train_t.is_empty() {
            continue;
        }
        // The training rows (normalised observations, actions), which DAgger extends.
        let mut obs_rows = math::gather_rows(norm_obs, od, &train_t);
        let mut act_rows = math::gather_rows(demos.actions, ad, &train_t);
        let mut policy = GaussianPolicy::new(od, ad, BC_HIDDEN, device);
        let mut optimizer = AdamConfig::new().init();
        let total = config.bc_steps + u64::from(rounds) * config.dagger_steps;
        let mut done = 0;
        let mut rows = Vec::with_capacity(256);
        type Progress<'p> = &'p mut dyn FnMut(&str, u64, u64, f64);
        let mut fit =
            |policy: GaussianPolicy, obs_rows: &[f32], act_rows: &[f32], steps: u64, rng: &mut Rng, done: &mut u64, progress: Progress| {
                let mut policy = policy;
                let n = (obs_rows.len() / od) as u64;
                for _ in 0..steps {
                    rows.clear();
                    for _ in 0..256 {
                        rows.push((rng.next_u64() % n) as usize);
                    }
                    let obs = tensor2(math::gather_rows(obs_rows, od, &rows), rows.len(), od, device);
                    let act = tensor2(math::gather_rows(act_rows, ad, &rows), rows.len(), ad, device);
                    let (log_prob, _) = policy.log_prob_and_entropy(obs, act);
                    let loss = log_prob.mean().neg();
                    let grads = GradientsParams::from_grads(loss.backward(), &policy);
                    policy = optimizer.step(config.learning_rate, policy, grads);
                    if done.is_multiple_of(50) || *done + 1 == total {
                        progress(&format!("bc {task}"), *done + 1, total, f64::from(loss.into_scalar::<f32>()));
                    }
                    *done += 1;
                }
                policy
            };
        policy = fit(policy, &obs_rows, &act_rows, config.bc_steps, rng, &mut done, progress);
        // The policy's mean action for raw observations, as the actors would compute it.
        let inner = &inner;
        let mean_action = |policy: &GaussianPolicy| {
            let valid = policy.valid();
            move |raw: &[f32], _: &[RowOf]| -> Vec<f32> {
                let mut obs = raw.to_vec();
                prepared.normaliser.apply(&mut obs);
                to_vec(valid.mean.forward(tensor2(obs, raw.len() / od, od, inner)))
            }
        };
        let eval_rows = if val_t.is_empty() { &train_t } else { &val_t };
        let held_out_mse = |policy: &GaussianPolicy| {
            let obs = tensor2(math::gather_rows(norm_obs, od, eval_rows), eval_rows.len(), od, inner);
            let act = tensor2(math::gather_rows(demos.actions, ad, eval_rows), eval_rows.len(), ad, inner);
            f64::from((policy.valid().mean.forward(obs) - act).square().mean().into_scalar::<f32>())
        };
        // The clone of the demonstrations alone: `ppo_bc` starts from it, as the paper's PPO+BC.
        cloned.mse.insert(task.clone(), held_out_mse(&policy));
        cloned.sections.push((format!("bc/{task}"), ids.to_bytes(&policy)?));
        let Some(expert) = expert.as_deref_mut() else { continue };
        let seed = episodes_seed(config, DAGGER_STREAM, task_index, EVALUATION);
        if config.bc_eval_episodes > 0 {
            progress(&format!("bc {task}: evaluation episodes"), 0, 0, f64::NAN);
            let eval = expert.rollouts(task_index, config.bc_eval_episodes, 0.0, seed, &mut mean_action(&policy))?;
            check_rollouts(&eval, od, ad).map_err(|e| PretrainError::Expert(format!("bc {task}, evaluation: {e}")))?;
            cloned.success.insert(task.clone(), eval.successes as f64 / eval.episodes.max(1) as f64);
        }
        if rounds == 0 {
            continue;
        }
        // DAgger on top (`ppo_bc_dagger`): the expert labels the states the clone visits.
        for round in 1..=rounds {
            let seed = episodes_seed(config, DAGGER_STREAM, task_index, round);
            let beta = config.dagger_beta.powi(round as i32);
            progress(&format!("bc {task}: DAgger round {round}, the expert labels"), 0, 0, f64::NAN);
            let visited = expert.rollouts(task_index, config.dagger_episodes, beta, seed, &mut mean_action(&policy))?;
            check_rollouts(&visited, od, ad).map_err(|e| PretrainError::Expert(format!("bc {task}, DAgger round {round}: {e}")))?;
            let mut obs = visited.obs;
            prepared.normaliser.apply(&mut obs);
            obs_rows.extend_from_slice(&obs);
            act_rows.extend_from_slice(&visited.labels);
            policy = fit(policy, &obs_rows, &act_rows, config.dagger_steps, rng, &mut done, progress);
        }
        if config.bc_eval_episodes > 0 {
            progress(&format!("bc {task}: DAgger evaluation episodes"), 0, 0, f64::NAN);
            let eval = expert.rollouts(task_index, config.bc_eval_episodes, 0.0, seed, &mut mean_action(&policy))?;
            check_rollouts(&eval, od, ad).map_err(|e| PretrainError::Expert(format!("bc {task}, DAgger evaluation: {e}")))?;
            cloned.dagger_success.insert(task.clone(), eval.successes as f64 / eval.episodes.max(1) as f64);
        }
        cloned.dagger_mse.insert(task.clone(), held_out_mse(&policy));
        cloned.sections.push((format!("bc_dagger/{task}"), ids.to_bytes(&policy)?));
    }
    Ok(cloned)
}

/// An expert's rollouts are whole rows of finite numbers.
pub(super) fn check_rollouts(visited: &ExpertRollouts, od: usize, ad: usize) -> Result<(), String> {
    let steps = visited.obs.len() / od;
    if !visited.obs.len().is_multiple_of(od) || visited.labels.len() != steps * ad {
        return Err(format!("{} observation and {} label values are not rows of {od} and {ad}", visited.obs.len(), visited.labels.len()));
    }
    if let Some(v) = visited.obs.iter().chain(&visited.labels).find(|v| !v.is_finite()) {
        return Err(format!("a non-finite value {v} among the visited states and labels"));
    }
    if visited.episode_of_row.len() != steps {
        return Err(format!("{} episode indices for {steps} visited states", visited.episode_of_row.len()));
    }
    if let Some(e) = visited.episode_of_row.iter().find(|&&e| e as usize >= visited.episodes) {
        return Err(format!("episode index {e} of {} episodes", visited.episodes));
    }
    if visited.successes > visited.episodes {
        return Err(format!("{} successes of {} episodes", visited.successes, visited.episodes));
    }
    Ok(())
}

/// The random stream of the skills' DAgger: its episode seeds, its z draws and its
/// training batches. It is not the main stream, so the BC sections trained after it are
/// the same with or without it.
pub(super) const SKILL_DAGGER_STREAM: u64 = 0x534b_4447;

/// The skills as a policy for [`BcExpert::rollouts`], as a skill-based run starts with
/// them: every H steps of an episode z ~ p(z | s) (the prior, which π_h starts as), and
/// each step the decoder's action a = π_off(s, z). Observations are normalised with the
/// dataset's statistics; `rng` draws z.
pub(super) fn skill_policy<'a>(
    vae: &'a SkillVae,
    normaliser: &'a ObsNormaliser,
    horizon: usize,
    rng: &'a mut Rng,
    device: &'a Device,
) -> impl FnMut(&[f32], &[RowOf]) -> Vec<f32> + 'a {
    let od = normaliser.dim();
    let latent = vae.prior.log_std.val().dims()[0];
    let log_std = to_vec(vae.prior.log_std.val());
    let mut z_of: BTreeMap<usize, Vec<f32>> = BTreeMap::new();
    move |raw: &[f32], rows: &[RowOf]| {
        let n = rows.len();
        let mut obs = raw.to_vec();
        normaliser.apply(&mut obs);
        let choose: Vec<usize> = (0..n).filter(|&k| rows[k].step.is_multiple_of(horizon) || !z_of.contains_key(&rows[k].episode)).collect();
        if !choose.is_empty() {
            let mean = to_vec(vae.prior.mean.forward(tensor2(math::gather_rows(&obs, od, &choose), choose.len(), od, device)));
            for (i, &k) in choose.iter().enumerate() {
                let z = (0..latent).map(|d| mean[i * latent + d] + log_std[d].exp() * rng.normal() as f32).collect();
                z_of.insert(rows[k].episode, z);
            }
        }
        let mut obs_z = Vec::with_capacity(n * (od + latent));
        for (k, row) in rows.iter().enumerate() {
            obs_z.extend_from_slice(&obs[k * od..(k + 1) * od]);
            obs_z.extend_from_slice(&z_of[&row.episode]);
        }
        to_vec(decode(&vae.decoder, tensor2(obs_z, n, od + latent, device)))
    }
}

/// Appends the visited states of `visited` (raw, normalised here) with the expert's labels
/// to `rows`, one episode after another, and the first step of each of their H-step windows
/// to `windows` (episode `usize::MAX`: not a demonstration).
pub(super) fn append_windows(
    visited: &ExpertRollouts,
    normaliser: &ObsNormaliser,
    horizon: usize,
    obs_rows: &mut Vec<f32>,
    act_rows: &mut Vec<f32>,
    windows: &mut Windows,
) {
    // `check_rollouts` has checked that the labels are whole rows of the action size.
    let (od, ad) = (normaliser.dim(), visited.labels.len() / visited.episode_of_row.len().max(1));
    let mut order: Vec<usize> = (0..visited.episode_of_row.len()).collect();
    // Stable: each episode's rows stay in step order.
    order.sort_by_key(|&r| visited.episode_of_row[r]);
    for episode in order.chunk_by(|&a, &b| visited.episode_of_row[a] == visited.episode_of_row[b]) {
        let base = obs_rows.len() / od;
        let mut obs = math::gather_rows(&visited.obs, od, episode);
        normaliser.apply(&mut obs);
        obs_rows.extend_from_slice(&obs);
        act_rows.extend_from_slice(&math::gather_rows(&visited.labels, ad, episode));
        if episode.len() >= horizon {
            windows.extend((base..=base + episode.len() - horizon).map(|first| (first, usize::MAX)));
        }
    }
}

/// DAgger for the skills (a Praxis addition: the DSR paper's skills see the demonstrations only).
/// The decoder is closed-loop and the prior is what π_h starts as, so a skill-based run
/// begins by driving them into states no demonstration holds, where neither has data —
/// the failure DAgger fixes for the BC policies. `config.skill_dagger_rounds` rounds: the
/// skills drive `config.skill_dagger_episodes` source episodes per task (round r executes
/// the expert's own action with probability `dagger_beta`^r), the expert labels every
/// visited state, the episodes' H-step windows (visited states, the expert's labels) join
/// the training windows, and the VAE and the prior train `config.skill_dagger_steps` more
/// steps on all of them. The encoder then reads what the expert meant to do from there,
/// the decoder learns to do it, and the prior learns which skill the expert would pick.
/// Returns the trained VAE.
#[allow(clippy::too_many_arguments)]
pub(super) fn skill_dagger(
    mut vae: SkillVae,
    optimizer: &mut ModuleOptimizer,
    prepared: &Prepared,
    demos: &Demos<'_>,
    tasks: &[(usize, &str)],
    train: &[(usize, usize)],
    config: &PretrainConfig,
    expert: &mut dyn BcExpert,
    device: &Device,
    progress: &mut dyn FnMut(&str, u64, u64, f64),
) -> Result<SkillVae, PretrainError> {
    let (od, ad, h) = (demos.obs_dim, demos.act_dim, config.horizon);
    let inner = device.clone().inner();
    let mut obs_rows = prepared.norm_obs.clone();
    let mut act_rows = demos.actions.to_vec();
    let mut windows: Windows = train.to_vec();
    let mut rng = Rng::stream(config.seed, SKILL_DAGGER_STREAM, 0);
    let total = u64::from(config.skill_dagger_rounds) * config.skill_dagger_steps;
    let mut done = 0;
    for round in 1..=config.skill_dagger_rounds {
        let beta = config.dagger_beta.powi(round as i32);
        let valid = vae.valid();
        for &(task, name) in tasks {
            progress(&format!("skills DAgger round {round}: the expert labels {name}"), 0, 0, f64::NAN);
            let seed = episodes_seed(config, SKILL_DAGGER_STREAM, task, round);
            let mut policy = skill_policy(&valid, &prepared.normaliser, h, &mut rng, &inner);
            let visited = expert.rollouts(task, config.skill_dagger_episodes, beta, seed, &mut policy)?;
            check_rollouts(&visited, od, ad).map_err(|e| PretrainError::Expert(format!("skills {name}, DAgger round {round}: {e}")))?;
            append_windows(&visited, &prepared.normaliser, h, &mut obs_rows, &mut act_rows, &mut windows);
        }
        let rows = Rows { obs: &obs_rows, actions: &act_rows, od, ad };
        for _ in 0..config.skill_dagger_steps {
            let mse;
            (vae, mse) = vae_step(vae, optimizer, rows, &windows, config, &mut rng, device);
            if done % 25 == 0 || done + 1 == total {
                progress("skills DAgger", done + 1, total, f64::from(mse.into_scalar::<f32>()));
            }
            done += 1;
        }
    }
    Ok(vae)
}

/// Each of `tasks`' success rate with the skills as the policy ([`skill_policy`]) on
/// `config.bc_eval_episodes` fresh source episodes: where a skill-based run starts.
pub(super) fn skill_success(
    vae: &SkillVae,
    prepared: &Prepared,
    demos: &Demos<'_>,
    tasks: &[(usize, &str)],
    config: &PretrainConfig,
    expert: &mut dyn BcExpert,
    device: &Device,
) -> Result<BTreeMap<String, f64>, PretrainError> {
    let mut rng = Rng::stream(config.seed, SKILL_DAGGER_STREAM, 1);
    let mut success = BTreeMap::new();
    for &(task, name) in tasks {
        let seed = episodes_seed(config, SKILL_DAGGER_STREAM, task, EVALUATION);
        let mut policy = skill_policy(vae, &prepared.normaliser, config.horizon, &mut rng, device);
        let eval = expert.rollouts(task, config.bc_eval_episodes, 0.0, seed, &mut policy)?;
        check_rollouts(&eval, demos.obs_dim, demos.act_dim)
            .map_err(|e| PretrainError::Expert(format!("skills {name}, evaluation: {e}")))?;
        success.insert(name.to_string(), eval.successes as f64 / eval.episodes.max(1) as f64);
    }
    Ok(success)
}
