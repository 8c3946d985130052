//! π_h of the multi-resolution algos: a choice over the resolutions and a head per
//! resolution, with its factorised log-density.

use burn::module::Module;
use burn::tensor::Tensor;

use crate::nets::{self, GaussianPolicy, Mlp};

/// π_h of a multi-resolution run (docs/algorithms.md, multi-resolution skills): a categorical choice π(c | s) over
/// L resolutions (logits from `choice`, its output layer scaled by 0.01 so the choice
/// starts uniform), one Gaussian head π_l(z | s) per resolution, and V_h(s).
///
/// Its action is the code z ⊕ one-hot(c), its log-density factorised, log π(c | s) +
/// Σ_l c_l log π_l(z | s): the multi-resolution paper's Eq. 4–5, so a decision's policy
/// gradient reaches the choice and the chosen head only. Its entropy is Σ_l H\[π_l\], every
/// head's (Eq. 5's η H[π_z^l] is not gated), and none of the choice (Eq. 4 has no entropy
/// term: "we removed the entropic loss for the choice").
#[derive(Module, Debug)]
pub struct MultiHigh {
    pub heads: Vec<GaussianPolicy>,
    pub choice: Mlp,
    pub value: Mlp,
}

impl MultiHigh {
    /// log π(c | s) `[n, L]` of observations `[n, obs]` (max-shifted log-softmax).
    pub fn choice_log_probs(&self, x: Tensor<2>) -> Tensor<2> {
        let logits = self.choice.forward(x);
        let max = logits.clone().detach().max_dim(1);
        let log_sum = (logits.clone() - max.clone()).exp().sum_dim(1).log() + max;
        logits - log_sum
    }
}

impl nets::PolicyValue for MultiHigh {
    fn policy_terms(&self, x: Tensor<2>, actions: Tensor<2>) -> nets::PolicyTerms {
        let [_, width] = actions.dims();
        let resolutions = self.heads.len();
        let latent = width - resolutions;
        let z = actions.clone().narrow(1, 0, latent);
        let one_hot = actions.narrow(1, latent, resolutions);
        let log_prob_c = (self.choice_log_probs(x.clone()) * one_hot.clone()).sum_dim(1);
        let (mut per_head, mut entropy) = (Vec::with_capacity(resolutions), None);
        for head in &self.heads {
            let (log_prob, head_entropy) = nets::gaussian_log_prob_entropy(head.mean.forward(x.clone()), head.log_std.val(), z.clone());
            per_head.push(log_prob.unsqueeze_dim::<2>(1));
            entropy = Some(match entropy {
                Some(sum) => sum + head_entropy,
                None => head_entropy,
            });
        }
        let log_prob_z = (Tensor::cat(per_head, 1) * one_hot).sum_dim(1);
        nets::PolicyTerms {
            log_prob: (log_prob_c + log_prob_z).squeeze_dim::<1>(1),
            entropy: entropy.expect("at least two resolutions"),
            gaussian: None,
        }
    }
    fn state_value(&self, x: Tensor<2>) -> Tensor<1> {
        self.value.forward(x).squeeze_dim::<1>(1)
    }
}
