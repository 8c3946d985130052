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

impl SkillLearner {
    /// The batches of one epoch (see [`HierLearner::update`]).
    pub(super) fn build(&self, groups: &[SegmentGroup]) -> Built {
        let aux = self.aux;
        let (od, l) = (self.obs_dim, aux.latent);
        let gamma_ta = self.config.ppo.gamma as f32;
        let lambda = self.config.ppo.gae_lambda as f32;
        // One discount rule per env step for every horizon: γ̃ is the discount of H_ref env
        // steps, so a transition of d steps is discounted by γ̃^(d / H_ref) and an env step by
        // γ̃^(1 / H_ref). A one-resolution transition counts its full horizon H (also when the
        // episode or epoch cut it short), so H = H_ref runs are exactly as they were.
        let multires = !self.horizons.is_empty();
        let reference = match self.config.dsr.reference_horizon {
            0 => self.config.segment_steps,
            h => h,
        } as f32;
        let horizon = if multires { reference } else { self.config.segment_steps as f32 };
        let gamma_step = gamma_ta.powf(1.0 / reference);
        let gamma_high = gamma_ta.powf(horizon / reference);
        let resolutions = self.horizons.len();
        let latent = self.skills.meta.latent_dim;
        // Per resolution: decisions, env steps, and the skills that reached success.
        let (mut chosen, mut chosen_steps, mut chosen_success) =
            (vec![0u64; resolutions], vec![0u64; resolutions], vec![0u64; resolutions]);
        let segment_objective = self.config.dsr.skill_objective == SkillObjective::Segment;

        // Every state, normalised, and the first state of every segment, in one pass.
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

        let mut high = Batch { obs_dim: od, act_dim: l, ..Default::default() };
        let low_width = match self.low {
            Low::Direct(_) => od + l,
            _ => od + l + aux.act,
        };
        let mut low = Batch { obs_dim: low_width, act_dim: aux.act, ..Default::default() };
        let mut rnd_inputs = Vec::new();
        let (mut alpha_sum, mut error_sum, mut steps) = (0.0f64, 0.0f64, 0usize);
        let mut errors = Vec::new();
        let mut alphas = Vec::new();
        let mut alpha_hist = [0u64; 10];
        let (mut seg_at, mut boot_at) = (0usize, 0usize);
        let learn_low = !matches!(self.low, Low::None);

        for group in groups {
            let count = group.segments.len();
            let values = &high_values[seg_at..seg_at + count];
            let boot_high = if group.bootstrap_obs().is_some() {
                boot_at += 1;
                boot_high_values[boot_at - 1]
            } else {
                0.0
            };
            let boot_obs_row = group.bootstrap_obs().map(|_| &boot_obs[(boot_at - 1) * od..boot_at * od]);
            let rewards: Vec<&[f32]> = group.segments.iter().map(|s| s.rewards.as_slice()).collect();
            let sums = math::segment_returns(&rewards);
            let (advantages, returns) = if multires {
                let durations: Vec<usize> = group.segments.iter().map(|s| s.steps()).collect();
                let discounts = math::ta_discounts(&durations, gamma_ta, reference);
                math::gae_discounted(&sums, &discounts, values, boot_high, lambda)
            } else {
                math::gae(&sums, values, boot_high, gamma_high, lambda)
            };
            for (j, segment) in group.segments.iter().enumerate() {
                let first = &segment.aux[..aux.dim()];
                if multires {
                    let c = praxis_policy::hier::choice_of(aux.z(first), latent, resolutions);
                    chosen[c] += 1;
                    chosen_steps[c] += segment.steps() as u64;
                    chosen_success[c] += u64::from(segment.flags & praxis_proto::frame::SUCCESS != 0);
                }
                high.obs.extend_from_slice(&high_obs[(seg_at + j) * od..(seg_at + j + 1) * od]);
                high.actions.extend_from_slice(aux.z(first));
                high.log_probs.push(aux.log_prob_high(first));
            }
            high.advantages.extend(advantages);
            high.returns.extend(returns);
            high.values.extend_from_slice(values);
            seg_at += count;

            // Per-step data of the group, for the low level and RND.
            let group_steps = group.steps();
            let mut obs_raw = Vec::with_capacity(group_steps * od);
            let mut z = Vec::with_capacity(group_steps * l);
            let mut a_dec = Vec::with_capacity(group_steps * aux.act);
            for segment in &group.segments {
                obs_raw.extend_from_slice(&segment.obs);
                for row in segment.aux.chunks_exact(aux.dim()) {
                    z.extend_from_slice(aux.z(row));
                    a_dec.extend_from_slice(aux.a_dec(row));
                    let alpha = aux.alpha(row);
                    alpha_sum += f64::from(alpha);
                    error_sum += f64::from(aux.rnd_error(row));
                    errors.push(aux.rnd_error(row));
                    alphas.push(f64::from(alpha));
                    alpha_hist[((alpha.clamp(0.0, 1.0) * 10.0) as usize).min(9)] += 1;
                    steps += 1;
                }
            }
            let obs = self.normalised(&obs_raw);
            if self.rnd_predictor.is_some() {
                rnd_inputs.extend(concat_rows(&[(&obs, od), (&z, l)], group_steps));
            }
            if !learn_low {
                continue;
            }
            let (x, width) = self.low_input(&obs, &z, &a_dec, group_steps);
            let low_values = self.low_values(&x, width);
            if segment_objective {
                let shaped = math::segment_shaped_rewards(&rewards, boot_high, gamma_high);
                let mut at = 0;
                for (segment, shaped) in group.segments.iter().zip(shaped) {
                    let n = segment.steps();
                    let (adv, ret) = math::gae(&shaped, &low_values[at..at + n], 0.0, 1.0, lambda);
                    low.advantages.extend(adv);
                    low.returns.extend(ret);
                    at += n;
                }
            } else {
                let boot_low = match boot_obs_row {
                    Some(row) => {
                        let last_z = &z[(group_steps - 1) * l..];
                        let decoder = &self.decoders[praxis_policy::hier::choice_of(last_z, latent, resolutions)];
                        let row_z = concat_rows(&[(row, od), (&last_z[..latent], latent)], 1);
                        let dec = to_vec(skills::decode(decoder, tensor2(row_z, 1, od + latent, &self.inner())));
                        let (xb, wb) = self.low_input(row, last_z, &dec, 1);
                        self.low_values(&xb, wb)[0]
                    }
                    None => 0.0,
                };
                let all_rewards: Vec<f32> = rewards.iter().flat_map(|r| r.iter().copied()).collect();
                let (adv, ret) = math::gae(&all_rewards, &low_values, boot_low, gamma_step, lambda);
                low.advantages.extend(adv);
                low.returns.extend(ret);
            }
            low.values.extend_from_slice(&low_values);
            low.obs.extend(x);
            for segment in &group.segments {
                low.actions.extend_from_slice(&segment.actions);
                low.log_probs.extend_from_slice(&segment.log_probs);
            }
        }
        let mut scalars = BTreeMap::new();
        if steps > 0 {
            scalars.insert("alpha/mean".into(), alpha_sum / steps as f64);
            scalars.insert("rnd/error_mean".into(), error_sum / steps as f64);
            errors.sort_by(f32::total_cmp);
            for (name, q) in [("p10", 0.1), ("p50", 0.5), ("p90", 0.9)] {
                scalars.insert(format!("rnd/error_{name}"), f64::from(errors[((errors.len() - 1) as f64 * q).round() as usize]));
            }
            for (i, count) in alpha_hist.iter().enumerate() {
                scalars.insert(format!("alpha/hist_{i}"), *count as f64 / steps as f64);
            }
        }
        scalars.insert("high/transitions".into(), high.len() as f64);
        let mut histograms = BTreeMap::new();
        if steps > 0 {
            histograms.insert("alpha".to_string(), alphas);
            if self.rnd_predictor.is_some() {
                histograms.insert("rnd/error".to_string(), errors.iter().map(|&e| f64::from(e)).collect());
            }
        }
        let decisions: u64 = chosen.iter().sum();
        let successes: u64 = chosen_success.iter().sum();
        if decisions > 0 {
            for (l, h) in self.horizons.iter().enumerate() {
                scalars.insert(format!("choice/frac_h{h}"), chosen[l] as f64 / decisions as f64);
                scalars.insert(format!("choice/steps_frac_h{h}"), chosen_steps[l] as f64 / steps as f64);
                if successes > 0 {
                    scalars.insert(format!("choice/success_frac_h{h}"), chosen_success[l] as f64 / successes as f64);
                }
            }
            scalars.insert("choice/duration_mean".into(), steps as f64 / decisions as f64);
        }
        Built { histograms, high, low, rnd_inputs, scalars }
    }
}
