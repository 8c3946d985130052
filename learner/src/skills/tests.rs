//! Tests of skill extraction, BC and DAgger against small demonstrations and a toy expert.

use super::*;

/// Two "skills" in a toy dataset: the action is +0.5 or −0.5 on every dimension for a
/// whole episode, the observation does not tell which. Only z can.
fn toy() -> (Vec<f32>, Vec<f32>, Vec<i64>, Vec<i32>) {
    let (mut obs, mut actions, mut ends, mut tasks) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut rng = Rng::new(9);
    for episode in 0..60 {
        let sign = if episode % 2 == 0 { 0.5 } else { -0.5 };
        for _ in 0..20 {
            obs.extend((0..3).map(|_| rng.normal() as f32));
            actions.extend((0..2).map(|_| sign + 0.05 * rng.normal() as f32));
        }
        ends.push(obs.len() as i64 / 3);
        tasks.push(0);
    }
    (obs, actions, ends, tasks)
}

#[test]
fn the_decoder_reproduces_held_out_segments_better_than_the_mean_action() {
    let (obs, actions, ends, tasks) = toy();
    let demos = Demos { obs: &obs, actions: &actions, episode_ends: &ends, task_id: &tasks, obs_dim: 3, act_dim: 2 };
    let config = PretrainConfig { steps: 300, bc_steps: 20, hidden: 32, encoder_hidden: 32, batch: 32, horizon: 5, ..Default::default() };
    // The toy's one task is named reach (any task the BC policies are looked up by).
    let out = pretrain(&demos, &["reach".into()], "toy", 0, &config, None, &mut |_, _, _, _| {}).unwrap();
    let v = &out.meta.validation;
    // The mean action is ≈ 0, so its error is ≈ 0.25; the skills must do much better.
    assert!(v.mean_action_mse > 0.2, "{v:?}");
    assert!(v.reconstruction_mse < 0.25 * v.mean_action_mse, "{v:?}");
    let file = SkillsFile::parse(out.file).unwrap();
    let loaded = load(&file, &Device::flex()).unwrap();
    assert_eq!(loaded.meta.horizon, 5);
    load_bc(&file, praxis_proto::config::Task::Reach, &Device::flex()).unwrap();
    assert!(
        load_bc(&file, praxis_proto::config::Task::SlipperyPush, &Device::flex()).unwrap_err().to_string().contains("bc/slippery_push")
    );
    // The demonstrations the clone was made of travel with it: the training episodes' steps, raw.
    let (demo_obs, demo_actions) = load_demos(&file, praxis_proto::config::Task::Reach).unwrap();
    let prepared = Prepared::new(&demos, &["reach".into()], &config, &[5]).unwrap();
    let steps: Vec<usize> = prepared.train_eps.iter().flat_map(|&e| episode_range(&demos, e)).collect();
    assert!(!steps.is_empty() && steps.len() < ends.len() * 20, "the held-out episodes stay out");
    assert_eq!(demo_obs, steps.iter().flat_map(|&i| obs[i * 3..(i + 1) * 3].to_vec()).collect::<Vec<f32>>());
    assert_eq!(demo_actions, steps.iter().flat_map(|&i| actions[i * 2..(i + 1) * 2].to_vec()).collect::<Vec<f32>>());
    assert!(load_demos(&file, praxis_proto::config::Task::SlipperyPush).unwrap_err().to_string().contains("demos/slippery_push/obs"));
}

/// A toy expert for DAgger: every rollout visits one state the demonstrations never
/// hold, (3, 3, 3), where it would act (0.9, 0.9); an episode succeeds when the
/// policy's first action there is above 0.6. Row r is step r / episodes of episode
/// r % episodes. It records what it was asked.
#[derive(Default)]
struct ToyExpert {
    asked: Vec<(usize, usize, f64, u64)>,
    rows: usize,
}

impl BcExpert for ToyExpert {
    fn rollouts(
        &mut self,
        task: usize,
        episodes: usize,
        beta: f64,
        seed: u64,
        policy: &mut RolloutPolicy<'_>,
    ) -> Result<ExpertRollouts, PretrainError> {
        self.asked.push((task, episodes, beta, seed));
        let obs = vec![3.0; self.rows * 3];
        let rows: Vec<RowOf> = (0..self.rows).map(|r| RowOf { episode: r % episodes, step: r / episodes }).collect();
        let actions = policy(&obs, &rows);
        let successes = actions.chunks(2).take(episodes).filter(|a| a[0] > 0.6).count();
        let episode_of_row = rows.iter().map(|r| r.episode as u32).collect();
        Ok(ExpertRollouts { obs, labels: vec![0.9; self.rows * 2], episode_of_row, episodes, successes })
    }
}

#[test]
fn dagger_adds_the_experts_labels_of_the_visited_states_and_measures_the_clone() {
    let (obs, actions, ends, tasks) = toy();
    let demos = Demos { obs: &obs, actions: &actions, episode_ends: &ends, task_id: &tasks, obs_dim: 3, act_dim: 2 };
    let config = PretrainConfig {
        steps: 5,
        bc_steps: 100,
        dagger_steps: 150,
        dagger_episodes: 10,
        bc_eval_episodes: 10,
        hidden: 16,
        encoder_hidden: 16,
        batch: 16,
        horizon: 5,
        skill_dagger_rounds: 0,
        ..Default::default()
    };
    let names = ["reach".to_string()];
    // Cloning the demonstrations alone: the state was never shown, the clone acts ≈ 0 there.
    let mut expert = ToyExpert { rows: 200, ..Default::default() };
    let cloned =
        pretrain(&demos, &names, "toy", 0, &PretrainConfig { dagger_rounds: 0, ..config.clone() }, Some(&mut expert), &mut |_, _, _, _| {})
            .unwrap();
    assert_eq!(cloned.meta.validation.bc_success["reach"], 0.0);
    assert_eq!(expert.asked.len(), 2, "only the skills' and the clone's evaluations: {:?}", expert.asked);
    assert!(
        cloned.meta.validation.bc_dagger_success.is_empty() && !cloned.file.windows(10).any(|w| w == b"bc_dagger/"),
        "no DAgger, no DAgger clone"
    );
    // Four rounds: the offline clone's evaluation, then β halves each round, each round has
    // its own seed, then the DAgger clone's evaluation at β = 0 on the offline clone's
    // episodes (after the skills' evaluation, the first question).
    let mut expert = ToyExpert { rows: 200, ..Default::default() };
    let out = pretrain(&demos, &names, "toy", 0, &config, Some(&mut expert), &mut |_, _, _, _| {}).unwrap();
    assert_eq!(expert.asked[0].2, 0.0);
    expert.asked.remove(0);
    let betas: Vec<f64> = expert.asked.iter().map(|a| a.2).collect();
    assert_eq!(betas, [0.0, 0.5, 0.25, 0.125, 0.0625, 0.0]);
    let seeds: std::collections::BTreeSet<u64> = expert.asked.iter().map(|a| a.3).collect();
    assert_eq!(seeds.len(), 5, "{:?}", expert.asked);
    assert_eq!(expert.asked[0].3, expert.asked[5].3, "both clones are evaluated on the same episodes");
    assert!(expert.asked.iter().all(|a| a.0 == 0 && a.1 == 10));
    let v = &out.meta.validation;
    assert_eq!((v.bc_success["reach"], v.bc_dagger_success["reach"]), (0.0, 1.0), "the DAgger clone acts as the expert there now");
    let again = SkillsFile::parse(out.file).unwrap();
    assert_eq!(again.meta.validation.bc_dagger_success, v.bc_dagger_success, "the skills file keeps it");
    let device = Device::flex();
    let (offline, dagger) = (
        load_bc(&again, praxis_proto::config::Task::Reach, &device).unwrap(),
        load_bc_dagger(&again, praxis_proto::config::Task::Reach, &device).unwrap(),
    );
    assert_ne!(nets::to_bytes(&offline).unwrap(), nets::to_bytes(&dagger).unwrap(), "two clones, two sections");
    assert!(
        load_bc_dagger(&SkillsFile::parse(cloned.file).unwrap(), praxis_proto::config::Task::Reach, &device)
            .unwrap_err()
            .to_string()
            .contains("--dagger-rounds")
    );
    // Without an expert nothing is measured, and nothing is recorded.
    let plain = pretrain(&demos, &names, "toy", 0, &config, None, &mut |_, _, _, _| {}).unwrap();
    assert!(plain.meta.validation.bc_success.is_empty());
    // An expert whose rows do not fit is refused, naming the round.
    struct Torn;
    impl BcExpert for Torn {
        fn rollouts(
            &mut self,
            _: usize,
            episodes: usize,
            _: f64,
            _: u64,
            _: &mut RolloutPolicy<'_>,
        ) -> Result<ExpertRollouts, PretrainError> {
            Ok(ExpertRollouts { obs: vec![0.0; 6], labels: vec![0.0; 3], episode_of_row: vec![0; 2], episodes, successes: 0 })
        }
    }
    let no_eval = PretrainConfig { bc_eval_episodes: 0, ..config.clone() };
    let err = pretrain(&demos, &names, "toy", 0, &no_eval, Some(&mut Torn), &mut |_, _, _, _| {}).err().unwrap().to_string();
    assert!(err.contains("bc reach, DAgger round 1") && err.contains("6 observation and 3 label values"), "{err}");
    let skill_rounds = PretrainConfig { skill_dagger_rounds: 1, ..config.clone() };
    let err = pretrain(&demos, &names, "toy", 0, &skill_rounds, Some(&mut Torn), &mut |_, _, _, _| {}).err().unwrap().to_string();
    assert!(err.contains("skills reach, DAgger round 1") && err.contains("6 observation and 3 label values"), "{err}");
}

/// The skills' DAgger: the skills drive (z from the prior every H steps), the expert's
/// labels of the states they visit join the windows, and the decoder then acts as the
/// expert there; the skills' success is measured before and after, and only the skills
/// change (the BC policies train on their own stream).
#[test]
fn skill_dagger_trains_the_skills_on_the_states_they_visit_with_the_experts_labels() {
    let (obs, actions, ends, tasks) = toy();
    let demos = Demos { obs: &obs, actions: &actions, episode_ends: &ends, task_id: &tasks, obs_dim: 3, act_dim: 2 };
    let config = PretrainConfig {
        steps: 200,
        bc_steps: 20,
        dagger_rounds: 0,
        skill_dagger_rounds: 0,
        skill_dagger_episodes: 10,
        skill_dagger_steps: 200,
        bc_eval_episodes: 10,
        hidden: 32,
        encoder_hidden: 32,
        batch: 32,
        horizon: 5,
        ..Default::default()
    };
    let names = ["reach".to_string()];
    let mut expert = ToyExpert { rows: 200, ..Default::default() };
    let before = pretrain(&demos, &names, "toy", 0, &config, Some(&mut expert), &mut |_, _, _, _| {}).unwrap();
    let mut expert = ToyExpert { rows: 200, ..Default::default() };
    let rounds = PretrainConfig { skill_dagger_rounds: 2, ..config.clone() };
    let after = pretrain(&demos, &names, "toy", 0, &rounds, Some(&mut expert), &mut |_, _, _, _| {}).unwrap();
    // Two rounds (β 0.5, 0.25), the skills' evaluation, the clone's evaluation.
    let betas: Vec<f64> = expert.asked.iter().map(|a| a.2).collect();
    assert_eq!(betas, [0.5, 0.25, 0.0, 0.0]);
    assert!(expert.asked.iter().all(|a| a.1 == 10));
    let (b, a) = (&before.meta.validation, &after.meta.validation);
    println!("skills' success before {:?}, after {:?}", b.skill_success, a.skill_success);
    assert!(a.skill_success["reach"] >= 0.8, "the decoder acts as the expert at (3, 3, 3) now: {a:?}");
    assert!(b.skill_success["reach"] <= 0.5, "{b:?}");
    // The decoder's own action there, for z from the prior.
    let loaded = load(&SkillsFile::parse(after.file.clone()).unwrap(), &Device::flex()).unwrap();
    let normaliser = ObsNormaliser::from_bytes(SkillsFile::parse(after.file.clone()).unwrap().section("obs_norm").unwrap(), 3).unwrap();
    let mut state = vec![3.0f32; 3];
    normaliser.apply(&mut state);
    let z = to_vec(loaded.prior().mean.forward(tensor2(state.clone(), 1, 3, &Device::flex())));
    let action = to_vec(decode(loaded.decoder(), tensor2([state, z].concat(), 1, 7, &Device::flex())));
    assert!(action.iter().all(|v| (v - 0.9).abs() < 0.1), "{action:?}");
    // The demonstrations' segments are still reproduced.
    assert!(a.reconstruction_mse < 0.25 * a.mean_action_mse, "{a:?}");
    // The same seed gives the same skills.
    let again = pretrain(&demos, &names, "toy", 0, &rounds, Some(&mut ToyExpert { rows: 200, ..Default::default() }), &mut |_, _, _, _| {})
        .unwrap();
    let decoded = |file: Vec<u8>| {
        let loaded = load(&SkillsFile::parse(file).unwrap(), &Device::flex()).unwrap();
        let obs_z: Vec<f32> = obs[..300].chunks(3).flat_map(|o| o.iter().copied().chain([0.3, -0.2, 0.1, 0.0])).collect();
        to_vec(decode(loaded.decoder(), tensor2(obs_z, 100, 7, &Device::flex())))
    };
    assert_eq!(decoded(after.file.clone()), decoded(again.file));
    assert_eq!(again.meta.validation, after.meta.validation);
    // The BC policies are the same numbers.
    let (fb, fa) = (SkillsFile::parse(before.file).unwrap(), SkillsFile::parse(after.file).unwrap());
    let bc_actions = |file: &SkillsFile| {
        let policy = load_bc(file, praxis_proto::config::Task::Reach, &Device::flex()).unwrap();
        to_vec(policy.mean.forward(tensor2(obs[..300].to_vec(), 100, 3, &Device::flex())))
    };
    assert_eq!(bc_actions(&fb), bc_actions(&fa));
}

/// Per-task validation: a dataset of a learnable task and one whose actions are noise
/// reports each task's own error, and the tasks' segments add up to all of them.
#[test]
fn validation_reports_each_tasks_own_reconstruction() {
    let (obs, mut actions, ends, mut tasks) = toy();
    let mut rng = Rng::new(4);
    for episode in 0..ends.len() {
        if episode % 4 >= 2 {
            tasks[episode] = 1;
            let start = if episode == 0 { 0 } else { ends[episode - 1] as usize };
            for a in &mut actions[start * 2..ends[episode] as usize * 2] {
                *a = 0.5 * rng.normal() as f32;
            }
        }
    }
    let demos = Demos { obs: &obs, actions: &actions, episode_ends: &ends, task_id: &tasks, obs_dim: 3, act_dim: 2 };
    let config = PretrainConfig { steps: 300, bc_steps: 20, hidden: 32, encoder_hidden: 32, batch: 32, horizon: 5, ..Default::default() };
    let names = ["reach".to_string(), "slippery_push".to_string()];
    let out = pretrain(&demos, &names, "toy", 0, &config, None, &mut |_, _, _, _| {}).unwrap();
    let v = &out.meta.validation;
    let (learnable, noise) = (&v.per_task["reach"], &v.per_task["slippery_push"]);
    assert_eq!(learnable.segments + noise.segments, v.segments);
    assert!(learnable.reconstruction_mse < 0.25 * learnable.mean_action_mse, "{learnable:?}");
    assert!(noise.reconstruction_mse > 3.0 * learnable.reconstruction_mse, "{noise:?} vs {learnable:?}");
    let weighted =
        (learnable.reconstruction_mse * learnable.segments as f64 + noise.reconstruction_mse * noise.segments as f64) / v.segments as f64;
    assert!((weighted - v.reconstruction_mse).abs() < 1e-4 * v.reconstruction_mse.max(1e-6), "{weighted} vs {v:?}");
    let again = SkillsFile::parse(out.file).unwrap();
    assert_eq!(again.meta.validation.per_task, v.per_task, "the skills file keeps them");
}

#[test]
fn malformed_demonstrations_are_refused_with_the_array_named() {
    let (obs, actions, ends, tasks) = toy();
    let base = Demos { obs: &obs, actions: &actions, episode_ends: &ends, task_id: &tasks, obs_dim: 3, act_dim: 2 };
    let names = ["toy".to_string()];
    let bad_ends = vec![5i64, 3];
    let bad_tasks = vec![0, 1];
    for (demos, needle) in [
        (Demos { actions: &actions[1..], ..base }, "actions"),
        (Demos { episode_ends: &bad_ends, task_id: &bad_tasks[..2], ..base }, "episode_ends[1]"),
        (Demos { task_id: &bad_tasks, episode_ends: &ends[..2], ..base }, "task_id[1]"),
    ] {
        let err = pretrain(&demos, &names, "toy", 0, &PretrainConfig { steps: 1, ..Default::default() }, None, &mut |_, _, _, _| {})
            .err()
            .unwrap()
            .to_string();
        assert!(err.contains(needle), "{needle}: {err}");
    }
}

#[test]
fn the_multi_resolution_vae_shares_its_trunks_and_sums_the_elbos() {
    let (obs, actions, ends, tasks) = toy();
    let demos = Demos { obs: &obs, actions: &actions, episode_ends: &ends, task_id: &tasks, obs_dim: 3, act_dim: 2 };
    let config = PretrainConfig { hidden: 8, encoder_hidden: 8, latent_dim: 2, batch: 4, ..Default::default() };
    let device = Device::flex();
    let _seeded = praxis_policy::nets::seed(&device, 5);
    let vae = MultiSkillVae::new(3, 2, 2, &config, &device);
    // Shapes: per resolution a last encoder layer and a first decoder layer; the rest once.
    assert_eq!((vae.encoder_heads.len(), vae.decoder_firsts.len(), vae.priors.len()), (2, 2, 2));
    assert_eq!(vae.decoder_firsts[1].weight.dims(), [3 + 2, 8]);
    assert_eq!((vae.decoder_mid.weight.dims(), vae.decoder_out.weight.dims()), ([8, 8], [8, 2]));
    assert_ne!(to_vec(vae.decoder_firsts[0].weight.val()), to_vec(vae.decoder_firsts[1].weight.val()));
    assert_eq!(to_vec(vae.decoder(0).l2.weight.val()), to_vec(vae.decoder(1).l2.weight.val()), "the decoders share their deeper layers");
    // Reference: resolution l's VAE assembled as a one-resolution VAE from its parts; the
    // multi-resolution loss of each resolution is that VAE's, and the total their sum.
    let prepared = Prepared::new(&demos, &["reach".into()], &config, &[2, 4]).unwrap();
    let mut total = 0.0f64;
    let mut reference_total = 0.0f64;
    for (l, h) in [2usize, 4].into_iter().enumerate() {
        let (train, _) = prepared.windows(&demos, h).unwrap();
        let batch = window_batch(Rows::of_demos(&prepared, &demos), &train[..4], h, &device);
        let (mean, log_std) = posterior(&vae.encoder, &vae.encoder_heads[l], batch.segments.clone());
        assert_eq!((mean.dims(), log_std.dims()), ([4, 2], [4, 2]));
        let (mse, kl, nll, decoded) = losses(&vae.view(l), &batch, h, None);
        assert_eq!(decoded.dims(), [4 * h, 2]);
        let one = SkillVae {
            encoder: vae.encoder.clone(),
            encoder_head: vae.encoder_heads[l].clone(),
            decoder: vae.decoder(l),
            prior: vae.priors[l].clone(),
        };
        let (r_mse, r_kl, r_nll, _) = losses(&one.view(), &batch, h, None);
        let elbo = |m: Tensor<1>, k: Tensor<1>, n: Tensor<1>| f64::from((m + k * config.beta + n).into_scalar::<f32>());
        total += elbo(mse, kl, nll);
        reference_total += elbo(r_mse, r_kl, r_nll);
    }
    assert!((total - reference_total).abs() < 1e-5, "{total} vs {reference_total}");
}

#[test]
fn multi_resolution_pretraining_reports_each_horizon_and_loads_every_decoder() {
    let (obs, actions, ends, tasks) = toy();
    let demos = Demos { obs: &obs, actions: &actions, episode_ends: &ends, task_id: &tasks, obs_dim: 3, act_dim: 2 };
    let config = PretrainConfig { steps: 300, bc_steps: 20, hidden: 32, encoder_hidden: 32, batch: 32, ..Default::default() };
    let out = pretrain_multires(&demos, &["reach".into()], "toy", 0, &config, &[3, 6], None, &mut |_, _, _, _| {}).unwrap();
    let m = &out.meta;
    assert_eq!((m.horizon, m.horizons.clone(), m.resolutions.len()), (6, vec![3, 6], 2));
    for (h, v) in m.horizons.iter().zip(&m.resolutions) {
        assert!(v.reconstruction_mse < 0.25 * v.mean_action_mse, "H = {h}: {v:?}");
    }
    let file = SkillsFile::parse(out.file).unwrap();
    let loaded = load(&file, &Device::flex()).unwrap();
    assert_eq!((loaded.decoders.len(), loaded.priors.len()), (2, 2));
    load_bc(&file, praxis_proto::config::Task::Reach, &Device::flex()).unwrap();
    let err =
        pretrain_multires(&demos, &["reach".into()], "toy", 0, &config, &[6, 3], None, &mut |_, _, _, _| {}).err().unwrap().to_string();
    assert!(err.contains("ascending"), "{err}");
    let err =
        pretrain_multires(&demos, &["reach".into()], "toy", 0, &config, &[3, 40], None, &mut |_, _, _, _| {}).err().unwrap().to_string();
    assert!(err.contains("40-step windows"), "{err}");
    let dagger = PretrainConfig { skill_dagger_rounds: 2, ..config };
    let err =
        pretrain_multires(&demos, &["reach".into()], "toy", 0, &dagger, &[3, 6], None, &mut |_, _, _, _| {}).err().unwrap().to_string();
    assert!(err.contains("skill_dagger_rounds 2"), "{err}");
}

#[test]
fn gaussian_nll_by_hand() {
    assert!((gaussian_nll(&[0.0], &[0.0], &[0.0]) - HALF_LN_2PI).abs() < 1e-12);
    assert!((gaussian_nll(&[1.0], &[0.0], &[0.0]) - (0.5 + HALF_LN_2PI)).abs() < 1e-12);
}
