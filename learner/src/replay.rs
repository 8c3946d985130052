//! The replay buffer of the off-policy algorithms: the transitions (s, a, r, s′, done) of
//! the epochs the learner has seen, up to a capacity, the oldest dropped first.
//!
//! It is kept as the epochs' blocks of rows, one block per epoch, never rewritten: a row is
//! `s | a | r | done | s′` (`2 obs + act + 2` floats). Capacity is kept row by row (the
//! oldest block loses its first rows), so the buffer holds exactly the newest `capacity`
//! transitions. Because a block never changes once appended, a checkpoint writes only the
//! epoch's new block and links the older ones from the previous checkpoint
//! ([`crate::checkpoint::SharedFile`]): the bytes a checkpoint adds per epoch are one
//! epoch's transitions, not the buffer.

use std::collections::VecDeque;
use std::path::Path;
use std::sync::Arc;

use praxis_proto::weights::f32s_to_bytes;
use serde::{Deserialize, Serialize};

use crate::checkpoint::SharedFile;
use crate::error::AlgoError;
use crate::rng::Rng;

/// The buffer's record in a checkpoint: which block files hold it, in order.
pub const RECORD_FILE: &str = "replay.json";

/// One epoch's transitions, as appended.
#[derive(Debug, Clone, PartialEq)]
struct Block {
    epoch: u32,
    /// `[rows, width]` row-major.
    rows: Arc<[f32]>,
    /// CRC-32 of the rows' little-endian bytes (the block file's).
    crc32: u32,
}

/// A minibatch of transitions, each field row-major.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Sample {
    pub obs: Vec<f32>,
    pub actions: Vec<f32>,
    pub rewards: Vec<f32>,
    /// 1 where the transition ended its episode by termination (no bootstrap), else 0.
    pub dones: Vec<f32>,
    pub next_obs: Vec<f32>,
}

/// The newest `capacity` transitions.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayBuffer {
    obs_dim: usize,
    act_dim: usize,
    capacity: usize,
    blocks: VecDeque<Block>,
    /// Rows of the first block already dropped.
    skip: usize,
    /// Rows held: the blocks' rows less `skip`.
    len: usize,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Record {
    obs_dim: usize,
    act_dim: usize,
    capacity: usize,
    skip: usize,
    blocks: Vec<BlockRecord>,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct BlockRecord {
    file: String,
    epoch: u32,
    rows: usize,
    crc32: u32,
}

fn block_file(prefix: &str, epoch: u32) -> String {
    format!("{prefix}replay-{epoch:06}.f32")
}

impl ReplayBuffer {
    pub fn new(obs_dim: usize, act_dim: usize, capacity: usize) -> Self {
        Self { obs_dim, act_dim, capacity: capacity.max(1), blocks: VecDeque::new(), skip: 0, len: 0 }
    }

    /// Floats per transition.
    pub fn width(&self) -> usize {
        2 * self.obs_dim + self.act_dim + 2
    }

    /// Transitions held.
    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Bytes the transitions take in memory (and on disk).
    pub fn bytes(&self) -> usize {
        self.blocks.iter().map(|b| b.rows.len() * 4).sum()
    }

    /// Appends epoch `epoch`'s transitions, rows of [`ReplayBuffer::width`] floats
    /// (`s | a | r | done | s′`), then drops the oldest beyond the capacity. An epoch's
    /// rows past the capacity on their own keep only their newest `capacity`.
    pub fn push_epoch(&mut self, epoch: u32, rows: Vec<f32>) {
        let width = self.width();
        assert!(rows.len().is_multiple_of(width), "rows of {width} floats");
        let mut rows = rows;
        if rows.len() / width > self.capacity {
            rows.drain(..rows.len() - self.capacity * width);
        }
        if rows.is_empty() {
            return;
        }
        self.len += rows.len() / width;
        let crc32 = crc32fast::hash(&f32s_to_bytes(&rows));
        self.blocks.push_back(Block { epoch, rows: rows.into(), crc32 });
        while self.len > self.capacity {
            let excess = self.len - self.capacity;
            let front = self.blocks.front().expect("rows are held in blocks");
            let live = front.rows.len() / width - self.skip;
            if live <= excess {
                self.blocks.pop_front();
                self.skip = 0;
                self.len -= live;
            } else {
                self.skip += excess;
                self.len -= excess;
            }
        }
    }

    /// Transition `index` (0 = the oldest held) as a row.
    #[cfg(test)]
    fn row(&self, index: usize) -> &[f32] {
        let width = self.width();
        let mut index = index + self.skip;
        for block in &self.blocks {
            let rows = block.rows.len() / width;
            if index < rows {
                return &block.rows[index * width..(index + 1) * width];
            }
            index -= rows;
        }
        unreachable!("index within len")
    }

    /// `batch` transitions drawn uniformly with replacement: index ⌊u · len⌋ for each
    /// `u` = `rng`'s next uniform.
    ///
    /// # Panics
    /// On an empty buffer.
    pub fn sample(&self, batch: usize, rng: &mut Rng) -> Sample {
        assert!(self.len > 0, "sampling an empty replay buffer");
        let indices: Vec<usize> = (0..batch).map(|_| ((rng.uniform() * self.len as f64) as usize).min(self.len - 1)).collect();
        // Sorted, the block of each is found in one walk; the draw's order is kept.
        let mut order: Vec<usize> = (0..batch).collect();
        order.sort_by_key(|&k| indices[k]);
        let (od, ad, width) = (self.obs_dim, self.act_dim, self.width());
        let mut out = Sample {
            obs: vec![0.0; batch * od],
            actions: vec![0.0; batch * ad],
            rewards: vec![0.0; batch],
            dones: vec![0.0; batch],
            next_obs: vec![0.0; batch * od],
        };
        let (mut block, mut first) = (0, 0);
        for k in order {
            let mut index = indices[k] + self.skip;
            while index - first >= self.blocks[block].rows.len() / width {
                first += self.blocks[block].rows.len() / width;
                block += 1;
            }
            index -= first;
            let row = &self.blocks[block].rows[index * width..(index + 1) * width];
            out.obs[k * od..(k + 1) * od].copy_from_slice(&row[..od]);
            out.actions[k * ad..(k + 1) * ad].copy_from_slice(&row[od..od + ad]);
            out.rewards[k] = row[od + ad];
            out.dones[k] = row[od + ad + 1];
            out.next_obs[k * od..(k + 1) * od].copy_from_slice(&row[od + ad + 2..]);
        }
        out
    }

    /// The checkpoint's files: `replay.json` (a record) and one shared file per block.
    pub fn records(&self) -> (Vec<u8>, Vec<SharedFile>) {
        self.records_named("")
    }

    /// [`ReplayBuffer::records`] with every file name prefixed by `prefix` (a learner with
    /// two buffers): `<prefix>replay.json` and `<prefix>replay-EPOCH.f32`.
    pub fn records_named(&self, prefix: &str) -> (Vec<u8>, Vec<SharedFile>) {
        let width = self.width();
        let record = Record {
            obs_dim: self.obs_dim,
            act_dim: self.act_dim,
            capacity: self.capacity,
            skip: self.skip,
            blocks: self
                .blocks
                .iter()
                .map(|b| BlockRecord { file: block_file(prefix, b.epoch), epoch: b.epoch, rows: b.rows.len() / width, crc32: b.crc32 })
                .collect(),
        };
        let shared =
            self.blocks.iter().map(|b| SharedFile { name: block_file(prefix, b.epoch), rows: b.rows.clone(), crc32: b.crc32 }).collect();
        (serde_json::to_vec_pretty(&record).expect("the replay record should serialise"), shared)
    }

    /// The buffer [`ReplayBuffer::records`] wrote to checkpoint `dir`; it must be of this
    /// buffer's dimensions and capacity. Errors name the file.
    pub fn restore(&self, dir: &Path) -> Result<Self, AlgoError> {
        self.restore_named(dir, "")
    }

    /// [`ReplayBuffer::restore`] of the files [`ReplayBuffer::records_named`] wrote.
    pub fn restore_named(&self, dir: &Path, prefix: &str) -> Result<Self, AlgoError> {
        let bad = |file: &str, reason: String| AlgoError::checkpoint(dir.join(file), reason);
        let record_file = format!("{prefix}{RECORD_FILE}");
        let bytes = std::fs::read(dir.join(&record_file)).map_err(|e| bad(&record_file, e.to_string()))?;
        let record: Record = serde_json::from_slice(&bytes).map_err(|e| bad(&record_file, e.to_string()))?;
        if (record.obs_dim, record.act_dim, record.capacity) != (self.obs_dim, self.act_dim, self.capacity) {
            let reason = format!(
                "a buffer of {} + {} dimensions and capacity {}; the run's is {} + {} and {}",
                record.obs_dim, record.act_dim, record.capacity, self.obs_dim, self.act_dim, self.capacity
            );
            return Err(bad(&record_file, reason));
        }
        let width = self.width();
        let mut out = Self::new(self.obs_dim, self.act_dim, self.capacity);
        for block in &record.blocks {
            if block.file != block_file(prefix, block.epoch) {
                return Err(bad(&record_file, format!("block file {:?} is not epoch {}'s", block.file, block.epoch)));
            }
            let bytes = std::fs::read(dir.join(&block.file)).map_err(|e| bad(&block.file, e.to_string()))?;
            if bytes.len() != block.rows * width * 4 || crc32fast::hash(&bytes) != block.crc32 {
                return Err(bad(
                    &block.file,
                    format!("not the {} rows of {width} floats {record_file} lists (size or CRC-32)", block.rows),
                ));
            }
            let rows: Vec<f32> = bytes.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
            out.len += block.rows;
            out.blocks.push_back(Block { epoch: block.epoch, rows: rows.into(), crc32: block.crc32 });
        }
        let first_rows = out.blocks.front().map_or(0, |b| b.rows.len() / width);
        if record.skip > 0 && record.skip >= first_rows {
            return Err(bad(&record_file, format!("skip = {}: the first block has {first_rows} rows", record.skip)));
        }
        out.skip = record.skip;
        out.len -= record.skip;
        if out.len > out.capacity {
            return Err(bad(&record_file, format!("{} transitions, more than the capacity {}", out.len, out.capacity)));
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rows of a 1 + 1 dimensional buffer (width 5) whose every float is `first + i`.
    fn rows(first: usize, n: usize) -> Vec<f32> {
        (first..first + n).flat_map(|i| [i as f32; 5]).collect()
    }

    fn held(buffer: &ReplayBuffer) -> Vec<f32> {
        (0..buffer.len()).map(|i| buffer.row(i)[0]).collect()
    }

    #[test]
    fn the_buffer_holds_exactly_the_newest_capacity_transitions() {
        let mut buffer = ReplayBuffer::new(1, 1, 10);
        assert_eq!(buffer.width(), 5);
        buffer.push_epoch(1, rows(0, 4));
        buffer.push_epoch(2, rows(4, 4));
        assert_eq!(held(&buffer), (0..8).map(|i| i as f32).collect::<Vec<_>>());
        // Past the capacity the oldest go first, row by row: the first block loses two.
        buffer.push_epoch(3, rows(8, 4));
        assert_eq!(held(&buffer), (2..12).map(|i| i as f32).collect::<Vec<_>>());
        assert_eq!((buffer.len(), buffer.skip, buffer.blocks.len()), (10, 2, 3));
        // Wrapping on: a block whose rows are all dropped leaves.
        buffer.push_epoch(4, rows(12, 3));
        assert_eq!(held(&buffer), (5..15).map(|i| i as f32).collect::<Vec<_>>());
        assert_eq!((buffer.skip, buffer.blocks.len()), (1, 3));
        // An epoch larger than the buffer keeps its newest rows alone.
        buffer.push_epoch(5, rows(100, 25));
        assert_eq!(held(&buffer), (115..125).map(|i| i as f32).collect::<Vec<_>>());
        assert_eq!((buffer.skip, buffer.blocks.len(), buffer.bytes()), (0, 1, 10 * 5 * 4));
        buffer.push_epoch(6, Vec::new());
        assert_eq!(buffer.len(), 10);
    }

    #[test]
    fn sampling_is_uniform_deterministic_per_seed_and_splits_rows_into_fields() {
        let mut buffer = ReplayBuffer::new(2, 1, 1000);
        // Row i: s = (i, i + 0.5), a = −i, r = i mod 2, done = i mod 3 == 0, s′ = (i + 1, i + 1.5).
        let row = |i: usize| {
            let i = i as f32;
            vec![i, i + 0.5, -i, i % 2.0, f32::from(u8::from(i % 3.0 == 0.0)), i + 1.0, i + 1.5]
        };
        buffer.push_epoch(1, (0..300).flat_map(row).collect());
        buffer.push_epoch(2, (300..700).flat_map(row).collect());
        buffer.push_epoch(3, (700..1200).flat_map(row).collect());
        assert_eq!(buffer.len(), 1000);
        let sample = buffer.sample(64, &mut Rng::new(3));
        assert_eq!(sample, buffer.sample(64, &mut Rng::new(3)), "one seed, one sample");
        assert_ne!(sample, buffer.sample(64, &mut Rng::new(4)));
        // Each drawn row is whole, and the k-th is the k-th uniform's: index ⌊u · len⌋ + 200.
        let mut rng = Rng::new(3);
        for k in 0..64 {
            let i = (rng.uniform() * 1000.0) as usize + 200;
            let want = row(i);
            assert_eq!(&sample.obs[2 * k..2 * k + 2], &want[..2]);
            assert_eq!((sample.actions[k], sample.rewards[k], sample.dones[k]), (want[2], want[3], want[4]));
            assert_eq!(&sample.next_obs[2 * k..2 * k + 2], &want[5..]);
        }
        // Uniform: over many draws each tenth of the buffer gets a tenth (± 5 σ).
        let mut counts = [0usize; 10];
        let large = buffer.sample(100_000, &mut Rng::new(11));
        for &s in large.obs.iter().step_by(2) {
            counts[(s as usize - 200) / 100] += 1;
        }
        let sigma = (100_000.0f64 * 0.1 * 0.9).sqrt();
        assert!(counts.iter().all(|&c| (c as f64 - 10_000.0).abs() < 5.0 * sigma), "{counts:?}");
    }

    #[test]
    fn the_buffer_restored_from_a_checkpoint_equals_the_one_written() {
        let dir = std::env::temp_dir().join(format!("praxis-replay-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let mut buffer = ReplayBuffer::new(1, 1, 10);
        for epoch in 1..=4 {
            buffer.push_epoch(epoch, rows(epoch as usize * 4, 4));
        }
        let (record, shared) = buffer.records();
        std::fs::write(dir.join(RECORD_FILE), &record).unwrap();
        for file in &shared {
            std::fs::write(dir.join(&file.name), f32s_to_bytes(&file.rows)).unwrap();
        }
        let restored = ReplayBuffer::new(1, 1, 10).restore(&dir).unwrap();
        assert_eq!(restored, buffer);
        assert_eq!(restored.sample(8, &mut Rng::new(2)), buffer.sample(8, &mut Rng::new(2)));
        // Another capacity, or a corrupt block, is refused, naming the file.
        let err = ReplayBuffer::new(1, 1, 11).restore(&dir).unwrap_err().to_string();
        assert!(err.contains(RECORD_FILE) && err.contains("capacity 10"), "{err}");
        let name = &shared[1].name;
        let mut bytes = std::fs::read(dir.join(name)).unwrap();
        bytes[3] ^= 1;
        std::fs::write(dir.join(name), bytes).unwrap();
        let err = ReplayBuffer::new(1, 1, 10).restore(&dir).unwrap_err().to_string();
        assert!(err.contains(name.as_str()) && err.contains("CRC-32"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
