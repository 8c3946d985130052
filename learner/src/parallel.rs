//! Data-parallel minibatches: one minibatch's gradient computed by several threads.
//!
//! burn 0.22 has no data-parallel trainer for a CPU device, but its autodiff graphs are
//! thread-safe (a global locator behind a mutex, one mutex per graph; graphs that share a
//! node are merged). So each shard but the first (which runs on the model itself) gets a
//! copy of the model whose parameters sit on fresh autodiff leaves — its graph shares no
//! node with another thread's — computes its part of
//! the loss and its gradients, and the gradients are summed in shard order on the calling
//! thread: the minibatch's gradient, whatever the timing, for one optimizer step.

use std::ops::Range;

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::optim::GradientsParams;
use burn::tensor::Tensor;

/// Fewest rows a data-parallel shard of a minibatch gets: below this a thread's
/// fixed costs outweigh its share of the arithmetic.
pub const MIN_SHARD_ROWS: usize = 128;

/// The contiguous row ranges a minibatch of `rows` rows is split into for `threads`
/// threads: as many shards as threads, but none under [`MIN_SHARD_ROWS`] rows (one shard
/// when the minibatch is small), sizes differing by at most one.
pub fn shard_rows(rows: usize, threads: usize) -> Vec<std::ops::Range<usize>> {
    let shards = threads.min(rows / MIN_SHARD_ROWS).max(1);
    let (base, extra) = (rows / shards, rows % shards);
    let mut start = 0;
    (0..shards)
        .map(|shard| {
            let end = start + base + usize::from(shard < extra);
            let range = start..end;
            start = end;
            range
        })
        .collect()
}

/// The model with every float parameter on a fresh autodiff leaf (same values, same
/// parameter ids): a shard's graph then shares no node with another thread's, so burn's
/// graph locator keeps them apart and each backward sees only its own shard.
struct FreshLeaves;

impl ModuleMapper for FreshLeaves {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        param.map(|tensor| tensor.detach())
    }
}

/// Sums the gradients of several shards parameter by parameter, in shard order.
struct SumShards<'a> {
    shards: &'a mut [GradientsParams],
    total: GradientsParams,
}

impl ModuleVisitor for SumShards<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let mut total: Option<Tensor<D>> = None;
        for shard in self.shards.iter_mut() {
            if let Some(grad) = shard.remove::<D>(param.id) {
                total = Some(match total {
                    Some(sum) => sum + grad,
                    None => grad,
                });
            }
        }
        if let Some(total) = total {
            self.total.register(param.id, total);
        }
    }
}

/// The gradients of a minibatch of `rows` rows computed shard by shard: `shard(model,
/// range)` returns the gradients of its part of the loss (terms summed over its rows and
/// divided by `rows`, so the parts add up to the minibatch's mean) and what else it
/// measured. Shards run on up to `threads` threads ([`shard_rows`]); with one shard it runs
/// on `model` itself on the calling thread. Returns the summed gradients and the shards'
/// outputs in row order.
pub fn gradients<M, T, F>(model: &M, rows: usize, threads: usize, shard: F) -> (GradientsParams, Vec<T>)
where
    M: Module,
    T: Send,
    F: Fn(&M, Range<usize>) -> (GradientsParams, T) + Sync,
{
    let ranges = shard_rows(rows, threads);
    if ranges.len() == 1 {
        let (grads, out) = shard(model, 0..rows);
        return (grads, vec![out]);
    }
    // The first shard runs on `model` itself, the others on copies on fresh leaves: no two
    // shards' graphs share a node.
    let copies: Vec<M> = ranges[1..].iter().map(|_| model.clone().map(&mut FreshLeaves)).collect();
    let shard = &shard;
    let results: Vec<(GradientsParams, T)> = std::thread::scope(|scope| {
        let handles: Vec<_> =
            ranges[1..].iter().cloned().zip(copies).map(|(range, copy)| scope.spawn(move || shard(&copy, range))).collect();
        let first = shard(model, ranges[0].clone());
        std::iter::once(first).chain(handles.into_iter().map(|h| h.join().expect("a data-parallel shard thread panicked"))).collect()
    });
    let (mut grads, outs): (Vec<GradientsParams>, Vec<T>) = results.into_iter().unzip();
    let mut sum = SumShards { shards: &mut grads, total: GradientsParams::new() };
    model.visit(&mut sum);
    (sum.total, outs)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nets::{Mlp, tensor2, to_vec};
    use burn::tensor::Device;

    #[test]
    #[allow(clippy::single_range_in_vec_init)] // one shard is a list of one range
    fn shards_cover_the_rows_evenly_and_never_get_too_small() {
        for (rows, threads, want) in [
            (512, 2, vec![0..256, 256..512]),
            (512, 3, vec![0..171, 171..342, 342..512]),
            (512, 8, vec![0..128, 128..256, 256..384, 384..512]),
            (200, 4, vec![0..200]),
            (256, 1, vec![0..256]),
            (0, 4, vec![0..0]),
        ] {
            assert_eq!(shard_rows(rows, threads), want, "{rows} rows on {threads} threads");
        }
    }

    /// The summed shard gradients are the full minibatch's gradient, whatever the thread
    /// count, and the same bits on every call.
    #[test]
    fn sharded_gradients_equal_the_whole_minibatchs() {
        let device = Device::flex().autodiff();
        let _seeded = praxis_policy::nets::seed(&device, 9);
        let model = Mlp::new(3, 16, 2, 1.0, &device);
        let rows = 512;
        let x: Vec<f32> = (0..rows * 3).map(|i| ((i * 37 % 101) as f32 / 50.0) - 1.0).collect();
        let y: Vec<f32> = (0..rows * 2).map(|i| ((i * 17 % 53) as f32 / 26.0) - 1.0).collect();
        let grads_of = |threads: usize| {
            let (grads, outs) = gradients(&model, rows, threads, |model, range| {
                let m = range.len();
                let input = tensor2(x[range.start * 3..range.end * 3].to_vec(), m, 3, &device);
                let target = tensor2(y[range.start * 2..range.end * 2].to_vec(), m, 2, &device);
                let loss = (model.forward(input) - target).square().sum() / (rows * 2) as f64;
                (GradientsParams::from_grads(loss.backward(), model), m)
            });
            assert_eq!(outs.iter().sum::<usize>(), rows, "every row in one shard");
            assert_eq!(outs.len(), shard_rows(rows, threads).len());
            let weight = to_vec(grads.get::<2>(model.l1.weight.id).expect("l1 weight gradient"));
            let bias = to_vec(grads.get::<1>(model.out.bias.as_ref().unwrap().id).expect("output bias gradient"));
            (weight, bias)
        };
        let whole = grads_of(1);
        assert!(whole.0.iter().any(|&g| g != 0.0));
        for threads in [2, 3, 4] {
            let sharded = grads_of(threads);
            for (a, b) in sharded.0.iter().chain(&sharded.1).zip(whole.0.iter().chain(&whole.1)) {
                assert!((a - b).abs() <= 1e-5 * (1.0 + b.abs()), "{threads} threads: {a} vs {b}");
            }
            assert_eq!(grads_of(threads), sharded, "{threads} threads: the same bits again");
        }
    }
}
