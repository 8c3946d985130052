//! The RND predictor's training over an epoch's (s, z) pairs.

use burn::module::Module;
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::tensor::Device;

use crate::math;
use crate::nets::{Mlp, tensor2, to_vec};
use crate::parallel;
use crate::rng::Rng;
use praxis_policy::hier::RND_OUT;

/// Minibatch of the RND predictor's passes.
pub const RND_MINIBATCH: usize = 256;

/// What one RND training needs besides the networks: the epoch's (s, z) rows
/// (`[n, width]`, row-major), the settings and the update's threads.
pub(super) struct RndTraining<'a> {
    pub(super) inputs: &'a [f32],
    pub(super) width: usize,
    pub(super) dsr: &'a praxis_proto::config::DsrConfig,
    pub(super) threads: usize,
    pub(super) device: &'a Device,
}

/// `rnd_rounds` passes of the predictor over every (s, z) of the epoch, minibatches of
/// [`RND_MINIBATCH`] data-parallel over the threads; returns the predictor and the mean
/// error after them. The target is frozen, so its outputs are computed once for the epoch's
/// inputs (one pass on the plain device) and read per minibatch.
pub(super) fn train_predictor(
    mut predictor: Mlp,
    target: &Mlp,
    optimizer: &mut ModuleOptimizer,
    training: &RndTraining<'_>,
    rng: &mut Rng,
) -> (Mlp, f64) {
    let (inputs, width, device) = (training.inputs, training.width, training.device);
    let n = inputs.len() / width;
    if n == 0 {
        return (predictor, 0.0);
    }
    let inner = device.clone().inner();
    let goals = to_vec(target.forward(tensor2(inputs.to_vec(), n, width, &inner)));
    let mut order: Vec<usize> = (0..n).collect();
    for _ in 0..training.dsr.rnd_rounds {
        rng.shuffle(&mut order);
        for chunk in order.chunks(RND_MINIBATCH) {
            let rows = |source: &[f32], w: usize| praxis_policy::math::gather_rows(source, w, chunk);
            let (x, goal) = (rows(inputs, width), rows(&goals, RND_OUT));
            let scale = 1.0 / (chunk.len() * RND_OUT) as f64;
            // The MSE over the minibatch, as the sum of its shards' parts.
            let (grads, _) = parallel::gradients(&predictor, chunk.len(), training.threads, |predictor, range| {
                let m = range.len();
                let x = tensor2(x[range.start * width..range.end * width].to_vec(), m, width, device);
                let goal = tensor2(goal[range.start * RND_OUT..range.end * RND_OUT].to_vec(), m, RND_OUT, device);
                let loss = (predictor.forward(x) - goal).square().sum() * scale;
                (GradientsParams::from_grads(loss.backward(), predictor), ())
            });
            predictor = optimizer.step(training.dsr.rnd_learning_rate, predictor, grads);
        }
    }
    let predicted = to_vec(predictor.valid().forward(tensor2(inputs.to_vec(), n, width, &inner)));
    (predictor, math::rnd_error_mean(&predicted, &goals, RND_OUT))
}
