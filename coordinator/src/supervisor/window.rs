//! The epoch rows a run keeps in memory: a bounded window of the newest.

use praxis_proto::grpc::EpochMetrics;

/// Epoch rows a run keeps in memory (what WatchRun replays first): the newest; every row
/// stays in its metrics.csv, which GetMetrics pages.
pub const EPOCH_WINDOW: usize = 1024;

/// Appends `metrics` to a run's epochs, dropping the oldest past [`EPOCH_WINDOW`].
pub(super) fn push_epoch(epochs: &mut Vec<EpochMetrics>, metrics: EpochMetrics) {
    if epochs.len() >= EPOCH_WINDOW {
        epochs.drain(..epochs.len() + 1 - EPOCH_WINDOW);
    }
    epochs.push(metrics);
}

/// The newest [`EPOCH_WINDOW`] of `rows`.
pub(super) fn newest<T>(rows: Vec<T>) -> impl Iterator<Item = T> {
    let skip = rows.len().saturating_sub(EPOCH_WINDOW);
    rows.into_iter().skip(skip)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_keeps_the_newest_epochs_in_a_bounded_window() {
        let mut epochs = Vec::new();
        for epoch in 1..=EPOCH_WINDOW as u32 + 10 {
            push_epoch(&mut epochs, EpochMetrics { epoch, ..Default::default() });
        }
        assert_eq!(epochs.len(), EPOCH_WINDOW);
        assert_eq!((epochs[0].epoch, epochs.last().unwrap().epoch), (11, EPOCH_WINDOW as u32 + 10));
        let rows: Vec<u32> = newest((1..=2000).collect()).collect();
        assert_eq!((rows.len(), rows[0]), (EPOCH_WINDOW, 2000 - EPOCH_WINDOW as u32 + 1));
        assert_eq!(newest(vec![1, 2]).collect::<Vec<_>>(), [1, 2]);
    }
}
