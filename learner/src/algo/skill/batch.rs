//! The batches of one epoch of a skill-based run: the high level's TA-MDP transitions,
//! the low level's steps, the RND inputs, and what they measure.

use super::*;

/// One epoch's batches and what building them measured.
pub(super) struct Built {
    pub(super) histograms: BTreeMap<String, Vec<f64>>,
    pub(super) high: Batch,
    pub(super) low: Batch,
    pub(super) rnd_inputs: Vec<f32>,
    pub(super) scalars: BTreeMap<String, f64>,
}

/// The epoch's discounting: γ̃ (`ppo.gamma`) discounts H_ref env steps, so a transition of
/// d steps is discounted by γ̃^(d / H_ref) and an env step by γ̃^(1 / H_ref). A
/// one-resolution transition counts its full horizon H (also when the episode or epoch
/// cut it short), so H = H_ref runs are exactly as they were.
struct Discounts {
    gamma_ta: f32,
    lambda: f32,
    reference: f32,
    multires: bool,
    /// Per env step.
    gamma_step: f32,
    /// Per one-resolution transition.
    gamma_high: f32,
}

/// One group's segments (an env's consecutive segments of the epoch) as the high and low
/// levels read them.
struct Group<'a> {
    group: &'a SegmentGroup,
    rewards: Vec<&'a [f32]>,
    /// V_h of the state after the group's last segment, 0 where the episode ended.
    boot_high: f32,
    /// That state, normalised, where the episode goes on.
    boot_obs: Option<&'a [f32]>,
}

/// What building the batches measures: the refinement weights and RND errors of every
/// step, and per resolution the decisions, their env steps and the skills that reached success.
struct Measured {
    alpha_sum: f64,
    error_sum: f64,
    steps: usize,
    errors: Vec<f32>,
    alphas: Vec<f64>,
    alpha_hist: [u64; 10],
    chosen: Vec<u64>,
    chosen_steps: Vec<u64>,
    chosen_success: Vec<u64>,
}

impl Measured {
    fn new(resolutions: usize) -> Self {
        Self {
            alpha_sum: 0.0,
            error_sum: 0.0,
            steps: 0,
            errors: Vec::new(),
            alphas: Vec::new(),
            alpha_hist: [0; 10],
            chosen: vec![0; resolutions],
            chosen_steps: vec![0; resolutions],
            chosen_success: vec![0; resolutions],
        }
    }

    fn step(&mut self, alpha: f32, error: f32) {
        self.alpha_sum += f64::from(alpha);
        self.error_sum += f64::from(error);
        self.errors.push(error);
        self.alphas.push(f64::from(alpha));
        self.alpha_hist[((alpha.clamp(0.0, 1.0) * 10.0) as usize).min(9)] += 1;
        self.steps += 1;
    }

    /// The scalars and histograms of what was measured; `rnd` whether the run has a predictor.
    fn finish(mut self, horizons: &[usize], high_transitions: usize, rnd: bool) -> (BTreeMap<String, f64>, BTreeMap<String, Vec<f64>>) {
        let steps = self.steps;
        let mut scalars = BTreeMap::new();
        if steps > 0 {
            scalars.insert("alpha/mean".into(), self.alpha_sum / steps as f64);
            scalars.insert("rnd/error_mean".into(), self.error_sum / steps as f64);
            self.errors.sort_by(f32::total_cmp);
            let errors = &self.errors;
            for (name, q) in [("p10", 0.1), ("p50", 0.5), ("p90", 0.9)] {
                scalars.insert(format!("rnd/error_{name}"), f64::from(errors[((errors.len() - 1) as f64 * q).round() as usize]));
            }
            for (i, count) in self.alpha_hist.iter().enumerate() {
                scalars.insert(format!("alpha/hist_{i}"), *count as f64 / steps as f64);
            }
        }
        scalars.insert("high/transitions".into(), high_transitions as f64);
        let mut histograms = BTreeMap::new();
        if steps > 0 {
            if rnd {
                histograms.insert("rnd/error".to_string(), self.errors.iter().map(|&e| f64::from(e)).collect());
            }
            histograms.insert("alpha".to_string(), self.alphas);
        }
        let decisions: u64 = self.chosen.iter().sum();
        let successes: u64 = self.chosen_success.iter().sum();
        if decisions > 0 {
            for (l, h) in horizons.iter().enumerate() {
                scalars.insert(format!("choice/frac_h{h}"), self.chosen[l] as f64 / decisions as f64);
                scalars.insert(format!("choice/steps_frac_h{h}"), self.chosen_steps[l] as f64 / steps as f64);
                if successes > 0 {
                    scalars.insert(format!("choice/success_frac_h{h}"), self.chosen_success[l] as f64 / successes as f64);
                }
            }
            scalars.insert("choice/duration_mean".into(), steps as f64 / decisions as f64);
        }
        (scalars, histograms)
    }
}

impl SkillLearner {
    /// The batches of one epoch (see `SkillLearner::update_groups`): every state normalised and
    /// valued once, then each group's high-level transitions and low-level steps.
    pub(super) fn build(&self, groups: &[SegmentGroup]) -> Built {
        let od = self.obs_dim;
        let discounts = self.discounts();
        let mut high_obs_raw = Vec::new();
        let mut boot_obs_raw = Vec::new();
        for group in groups {
            for segment in &group.segments {
                high_obs_raw.extend_from_slice(&segment.obs[..od]);
            }
            if let Some(obs) = group.bootstrap_obs() {
                boot_obs_raw.extend_from_slice(obs);
            }
        }
        let high_obs = self.normalised(&high_obs_raw);
        let boot_obs = self.normalised(&boot_obs_raw);
        let high_values = self.high_values(&high_obs);
        let boot_high_values = self.high_values(&boot_obs);

        let mut high = Batch { obs_dim: od, act_dim: self.aux.latent, ..Default::default() };
        let low_width = match self.low {
            Low::Direct(_) => od + self.aux.latent,
            _ => od + self.aux.latent + self.aux.act,
        };
        let mut low = Batch { obs_dim: low_width, act_dim: self.aux.act, ..Default::default() };
        let mut rnd_inputs = Vec::new();
        let mut measured = Measured::new(self.horizons.len());
        let (mut seg_at, mut boot_at) = (0usize, 0usize);
        for group in groups {
            let count = group.segments.len();
            let (boot_high, boot_obs) = if group.bootstrap_obs().is_some() {
                boot_at += 1;
                (boot_high_values[boot_at - 1], Some(&boot_obs[(boot_at - 1) * od..boot_at * od]))
            } else {
                (0.0, None)
            };
            let rewards = group.segments.iter().map(|s| s.rewards.as_slice()).collect();
            let g = Group { group, rewards, boot_high, boot_obs };
            let obs = &high_obs[seg_at * od..(seg_at + count) * od];
            self.add_high(&g, obs, &high_values[seg_at..seg_at + count], &discounts, &mut high, &mut measured);
            seg_at += count;
            self.add_low(&g, &discounts, &mut low, &mut rnd_inputs, &mut measured);
        }
        let (scalars, histograms) = measured.finish(&self.horizons, high.len(), self.rnd_predictor.is_some());
        Built { histograms, high, low, rnd_inputs, scalars }
    }

    fn discounts(&self) -> Discounts {
        let gamma_ta = self.config.ppo.gamma as f32;
        let multires = !self.horizons.is_empty();
        let reference = match self.config.dsr.reference_horizon {
            0 => self.config.segment_steps,
            h => h,
        } as f32;
        let horizon = if multires { reference } else { self.config.segment_steps as f32 };
        Discounts {
            gamma_ta,
            lambda: self.config.ppo.gae_lambda as f32,
            reference,
            multires,
            gamma_step: gamma_ta.powf(1.0 / reference),
            gamma_high: gamma_ta.powf(horizon / reference),
        }
    }

    /// The group's TA-MDP transitions: its segments' first states `obs` (normalised), their
    /// values, latents and log-probabilities, and GAE over the segments' reward sums.
    fn add_high(&self, g: &Group<'_>, obs: &[f32], values: &[f32], d: &Discounts, high: &mut Batch, measured: &mut Measured) {
        let (aux, od) = (self.aux, self.obs_dim);
        let sums = math::segment_returns(&g.rewards);
        let (advantages, returns) = if d.multires {
            let durations: Vec<usize> = g.group.segments.iter().map(|s| s.steps()).collect();
            let discounts = math::ta_discounts(&durations, d.gamma_ta, d.reference);
            math::gae_discounted(&sums, &discounts, values, g.boot_high, d.lambda)
        } else {
            math::gae(&sums, values, g.boot_high, d.gamma_high, d.lambda)
        };
        let (latent, resolutions) = (self.skills.meta.latent_dim, self.horizons.len());
        for (j, segment) in g.group.segments.iter().enumerate() {
            let first = &segment.aux[..aux.dim()];
            if d.multires {
                let c = praxis_policy::hier::choice_of(aux.z(first), latent, resolutions);
                measured.chosen[c] += 1;
                measured.chosen_steps[c] += segment.steps() as u64;
                measured.chosen_success[c] += u64::from(segment.flags & praxis_proto::frame::SUCCESS != 0);
            }
            high.obs.extend_from_slice(&obs[j * od..(j + 1) * od]);
            high.actions.extend_from_slice(aux.z(first));
            high.log_probs.push(aux.log_prob_high(first));
        }
        high.advantages.extend(advantages);
        high.returns.extend(returns);
        high.values.extend_from_slice(values);
    }

    /// The group's per-step data: the RND inputs (s, z), and where the low level learns its
    /// steps with their advantages under the run's skill objective.
    fn add_low(&self, g: &Group<'_>, d: &Discounts, low: &mut Batch, rnd_inputs: &mut Vec<f32>, measured: &mut Measured) {
        let (aux, od, l) = (self.aux, self.obs_dim, self.aux.latent);
        let group_steps = g.group.steps();
        let mut obs_raw = Vec::with_capacity(group_steps * od);
        let mut z = Vec::with_capacity(group_steps * l);
        let mut a_dec = Vec::with_capacity(group_steps * aux.act);
        for segment in &g.group.segments {
            obs_raw.extend_from_slice(&segment.obs);
            for row in segment.aux.chunks_exact(aux.dim()) {
                z.extend_from_slice(aux.z(row));
                a_dec.extend_from_slice(aux.a_dec(row));
                measured.step(aux.alpha(row), aux.rnd_error(row));
            }
        }
        let obs = self.normalised(&obs_raw);
        if self.rnd_predictor.is_some() {
            rnd_inputs.extend(concat_rows(&[(&obs, od), (&z, l)], group_steps));
        }
        if matches!(self.low, Low::None) {
            return;
        }
        let (x, width) = self.low_input(&obs, &z, &a_dec, group_steps);
        let low_values = self.low_values(&x, width);
        if self.config.dsr.skill_objective == SkillObjective::Segment {
            let shaped = math::segment_shaped_rewards(&g.rewards, g.boot_high, d.gamma_high);
            let mut at = 0;
            for (segment, shaped) in g.group.segments.iter().zip(shaped) {
                let n = segment.steps();
                let (adv, ret) = math::gae(&shaped, &low_values[at..at + n], 0.0, 1.0, d.lambda);
                low.advantages.extend(adv);
                low.returns.extend(ret);
                at += n;
            }
        } else {
            let boot_low = match g.boot_obs {
                Some(row) => self.boot_low_value(row, &z[(group_steps - 1) * l..]),
                None => 0.0,
            };
            let all_rewards: Vec<f32> = g.rewards.iter().flat_map(|r| r.iter().copied()).collect();
            let (adv, ret) = math::gae(&all_rewards, &low_values, boot_low, d.gamma_step, d.lambda);
            low.advantages.extend(adv);
            low.returns.extend(ret);
        }
        low.values.extend_from_slice(&low_values);
        low.obs.extend(x);
        for segment in &g.group.segments {
            low.actions.extend_from_slice(&segment.actions);
            low.log_probs.extend_from_slice(&segment.log_probs);
        }
    }

    /// V_l of the state `row` (normalised) after the group, under the last step's latent
    /// `last_z`, with the skill its decoder gives there.
    fn boot_low_value(&self, row: &[f32], last_z: &[f32]) -> f32 {
        let (od, latent) = (self.obs_dim, self.skills.meta.latent_dim);
        let decoder = &self.decoders[praxis_policy::hier::choice_of(last_z, latent, self.horizons.len())];
        let row_z = concat_rows(&[(row, od), (&last_z[..latent], latent)], 1);
        let dec = to_vec(skills::decode(decoder, tensor2(row_z, 1, od + latent, &self.inner())));
        let (xb, wb) = self.low_input(row, last_z, &dec, 1);
        self.low_values(&xb, wb)[0]
    }
}
