//! TensorBoard event files (`events.out.tfevents.*`): TFRecord-framed `Event` protobufs
//! holding scalar, histogram and image summaries, the format TensorBoard's
//! `EventAccumulator` reads.
//!
//! A record is `length u64 | masked_crc32c(length) u32 | data | masked_crc32c(data) u32`,
//! little-endian, where masked(c) = ((c >> 15) | (c << 17)) + 0xa282ead8.

use std::io::Write;
use std::path::{Path, PathBuf};

use praxis_proto::tensorboard::{Event, HistogramProto, Summary, event, summary};
use prost::Message;

/// CRC-32C (Castagnoli), the checksum of TFRecord framing.
pub fn crc32c(data: &[u8]) -> u32 {
    const POLY: u32 = 0x82f6_3b78;
    let mut crc = !0u32;
    for &byte in data {
        crc ^= u32::from(byte);
        for _ in 0..8 {
            crc = if crc & 1 != 0 { (crc >> 1) ^ POLY } else { crc >> 1 };
        }
    }
    !crc
}

fn masked_crc(data: &[u8]) -> u32 {
    let crc = crc32c(data);
    crc.rotate_right(15).wrapping_add(0xa282_ead8)
}

/// Frames `data` as one TFRecord.
pub fn record(data: &[u8]) -> Vec<u8> {
    let length = (data.len() as u64).to_le_bytes();
    let mut out = Vec::with_capacity(data.len() + 16);
    out.extend_from_slice(&length);
    out.extend_from_slice(&masked_crc(&length).to_le_bytes());
    out.extend_from_slice(data);
    out.extend_from_slice(&masked_crc(data).to_le_bytes());
    out
}

/// Buckets of a TensorBoard histogram of `values`.
pub const HISTOGRAM_BUCKETS: usize = 30;

/// The histogram of `values` (non-finite ones left out) as TensorBoard stores it:
/// [`HISTOGRAM_BUCKETS`] equal-width buckets from min to max, each with its right edge in
/// `bucket_limit` and its count in `bucket` (a value on an edge counts in the bucket
/// below it; every value equal to max in the last), plus min, max, count, sum and sum of
/// squares.
pub fn histogram(values: &[f64]) -> HistogramProto {
    let finite: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    let Some(min) = finite.iter().copied().reduce(f64::min) else { return HistogramProto::default() };
    let max = finite.iter().copied().fold(min, f64::max);
    let width = if max > min { (max - min) / HISTOGRAM_BUCKETS as f64 } else { 1.0 };
    let buckets = if max > min { HISTOGRAM_BUCKETS } else { 1 };
    let mut bucket = vec![0.0; buckets];
    for &v in &finite {
        let index = (((v - min) / width).ceil() as usize).saturating_sub(1).min(buckets - 1);
        bucket[index] += 1.0;
    }
    HistogramProto {
        min,
        max,
        num: finite.len() as f64,
        sum: finite.iter().sum(),
        sum_squares: finite.iter().map(|v| v * v).sum(),
        bucket_limit: (1..=buckets).map(|i| if i == buckets { max } else { min + width * i as f64 }).collect(),
        bucket,
    }
}

fn wall_time() -> f64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64())
}

/// Appends scalar summaries to one event file of a run directory.
pub struct EventWriter {
    file: std::fs::File,
    pub path: PathBuf,
}

impl EventWriter {
    /// Creates `events.out.tfevents.<seconds>.<host>` in `dir` with the version record.
    pub fn create(dir: &Path) -> std::io::Result<Self> {
        let host = std::fs::read_to_string("/proc/sys/kernel/hostname").map_or_else(|_| "praxis".to_string(), |h| h.trim().to_string());
        let path = dir.join(format!("events.out.tfevents.{}.{host}", wall_time() as u64));
        let mut writer = Self { file: std::fs::File::create(&path)?, path };
        let version = Event { wall_time: wall_time(), step: 0, what: Some(event::What::FileVersion("brain.Event:2".into())) };
        writer.file.write_all(&record(&version.encode_to_vec()))?;
        Ok(writer)
    }

    /// Writes every `(tag, value)` at `step` as one event, and flushes it.
    pub fn scalars<'a>(&mut self, step: i64, scalars: impl IntoIterator<Item = (&'a str, f64)>) -> std::io::Result<()> {
        let value = scalars
            .into_iter()
            .map(|(tag, v)| summary::Value { tag: tag.to_string(), value: Some(summary::value::Value::SimpleValue(v as f32)) })
            .collect();
        self.summary(step, value)
    }

    /// Writes the histogram of each `(tag, values)` at `step` as one event.
    pub fn histograms<'a>(&mut self, step: i64, histograms: impl IntoIterator<Item = (&'a str, &'a [f64])>) -> std::io::Result<()> {
        let value = histograms
            .into_iter()
            .map(|(tag, values)| summary::Value { tag: tag.to_string(), value: Some(summary::value::Value::Histo(histogram(values))) })
            .collect();
        self.summary(step, value)
    }

    /// Writes an RGB PNG of `width` × `height` as the image `tag` at `step`.
    pub fn image(&mut self, step: i64, tag: &str, png: Vec<u8>, width: usize, height: usize) -> std::io::Result<()> {
        let image = summary::Image { height: height as i32, width: width as i32, colorspace: 3, encoded_image_string: png };
        self.summary(step, vec![summary::Value { tag: tag.to_string(), value: Some(summary::value::Value::Image(image)) }])
    }

    fn summary(&mut self, step: i64, value: Vec<summary::Value>) -> std::io::Result<()> {
        let event = Event { wall_time: wall_time(), step, what: Some(event::What::Summary(Summary { value })) };
        self.file.write_all(&record(&event.encode_to_vec()))?;
        self.file.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32c_matches_the_standard_check_value() {
        assert_eq!(crc32c(b"123456789"), 0xe306_9283);
        assert_eq!(crc32c(b""), 0);
    }

    #[test]
    fn histograms_count_every_value_in_equal_buckets_against_a_plain_count() {
        let values: Vec<f64> = (0..1000).map(|i| ((i * 37) % 101) as f64 / 100.0).chain([f64::NAN]).collect();
        let h = histogram(&values);
        assert_eq!((h.min, h.max, h.num), (0.0, 1.0, 1000.0));
        assert_eq!((h.bucket.len(), h.bucket_limit.len()), (HISTOGRAM_BUCKETS, HISTOGRAM_BUCKETS));
        assert!(h.bucket_limit.windows(2).all(|w| w[0] < w[1]) && h.bucket_limit[HISTOGRAM_BUCKETS - 1] == 1.0);
        // Reference: count each value into the first bucket whose right edge reaches it.
        let mut plain = vec![0.0; HISTOGRAM_BUCKETS];
        for &v in values.iter().filter(|v| v.is_finite()) {
            plain[h.bucket_limit.iter().position(|&limit| v <= limit + 1e-12).unwrap()] += 1.0;
        }
        assert_eq!(h.bucket, plain);
        assert!((h.sum - values.iter().filter(|v| v.is_finite()).sum::<f64>()).abs() < 1e-9);
        let one = histogram(&[0.5, 0.5]);
        assert_eq!((one.bucket, one.bucket_limit), (vec![2.0], vec![0.5]));
        assert_eq!(histogram(&[]).num, 0.0);
    }

    #[test]
    fn records_frame_their_data() {
        let framed = record(b"abc");
        assert_eq!(framed.len(), 8 + 4 + 3 + 4);
        assert_eq!(u64::from_le_bytes(framed[..8].try_into().unwrap()), 3);
        assert_eq!(&framed[12..15], b"abc");
        let event = Event::decode(&Event { wall_time: 1.0, step: 7, what: None }.encode_to_vec()[..]).unwrap();
        assert_eq!(event.step, 7);
    }
}
