//! Weight frames: what the learner publishes on `praxis/<run>/weights`.
//!
//! One sample per policy version: a [`WeightsHeader`] user header and a `[u8]` payload
//! holding a blob, a small container of named sections (network records in burnpack,
//! observation-normalisation statistics as little-endian f32). The header carries the
//! blob's length and CRC-32, so a torn or foreign blob is refused before it is parsed.
//!
//! ```text
//! blob     = magic "PXWB" | section_count u32 | section*
//! section  = name_len u16 | name (utf-8) | data_len u64 | data
//! ```

use iceoryx2::prelude::ZeroCopySend;
use thiserror::Error;

use crate::WIRE_VERSION;

/// `b"PXWT"` read as a little-endian u32.
pub const WEIGHTS_MAGIC: u32 = u32::from_le_bytes(*b"PXWT");
const BLOB_MAGIC: &[u8; 4] = b"PXWB";

/// The run is over: actors exit after reading this frame instead of stepping.
pub const FINAL: u16 = 1 << 0;

/// Header of a weight frame; the iceoryx2 user header.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[repr(C)]
pub struct WeightsHeader {
    pub magic: u32,
    pub wire_version: u16,
    pub flags: u16,
    pub run_tag: u64,
    /// Epoch these weights act in.
    pub policy_version: u64,
    /// Environment steps each actor collects with these weights before its marker.
    pub quota_env_steps: u64,
    pub blob_len: u64,
    /// CRC-32 (IEEE) of the blob.
    pub checksum: u32,
    pub reserved: u32,
}

const _: () = assert!(std::mem::size_of::<WeightsHeader>() == 48);

/// Bytes of [`WeightsHeader::to_le_bytes`].
pub const HEADER_BYTES: usize = 48;

impl WeightsHeader {
    /// The header as it crosses a network (a host relay): every field little-endian, in
    /// declaration order, [`HEADER_BYTES`] long.
    pub fn to_le_bytes(&self) -> [u8; HEADER_BYTES] {
        crate::le::Writer::default()
            .put(&self.magic.to_le_bytes())
            .put(&self.wire_version.to_le_bytes())
            .put(&self.flags.to_le_bytes())
            .put(&self.run_tag.to_le_bytes())
            .put(&self.policy_version.to_le_bytes())
            .put(&self.quota_env_steps.to_le_bytes())
            .put(&self.blob_len.to_le_bytes())
            .put(&self.checksum.to_le_bytes())
            .put(&self.reserved.to_le_bytes())
            .finish()
    }

    /// The inverse of [`Self::to_le_bytes`]; any other length is refused. The fields are
    /// checked by [`validate`] where the blob is used (every actor).
    pub fn from_le_bytes(bytes: &[u8]) -> Result<Self, String> {
        let mut r = crate::le::Reader::<HEADER_BYTES>::new(bytes, "weights header")?;
        Ok(Self {
            magic: r.u32(),
            wire_version: r.u16(),
            flags: r.u16(),
            run_tag: r.u64(),
            policy_version: r.u64(),
            quota_env_steps: r.u64(),
            blob_len: r.u64(),
            checksum: r.u32(),
            reserved: r.u32(),
        })
    }
}

#[derive(Debug, Error, PartialEq)]
pub enum WeightsError {
    #[error("bad magic {0:#010x}")]
    BadMagic(u32),
    #[error("wire version {got}, expected {WIRE_VERSION}")]
    WireVersion { got: u16 },
    #[error("run tag {got:#018x} is not this run's {expected:#018x}")]
    RunTag { got: u64, expected: u64 },
    #[error("header says the blob is {header} bytes, the payload is {payload}")]
    Length { header: u64, payload: usize },
    #[error("checksum {got:#010x}, header says {expected:#010x}")]
    Checksum { got: u32, expected: u32 },
    #[error("blob is malformed: {0}")]
    Blob(&'static str),
    #[error("blob has no section {0:?}")]
    MissingSection(String),
}

/// Builds a weight frame's header for `blob`.
pub fn weights_header(run_tag: u64, policy_version: u64, quota_env_steps: u64, flags: u16, blob: &[u8]) -> WeightsHeader {
    WeightsHeader {
        magic: WEIGHTS_MAGIC,
        wire_version: WIRE_VERSION,
        flags,
        run_tag,
        policy_version,
        quota_env_steps,
        blob_len: blob.len() as u64,
        checksum: crc32fast::hash(blob),
        reserved: 0,
    }
}

/// Validates a weight frame against the run and its own checksum.
pub fn validate(header: &WeightsHeader, payload: &[u8], run_tag: u64) -> Result<(), WeightsError> {
    if header.magic != WEIGHTS_MAGIC {
        return Err(WeightsError::BadMagic(header.magic));
    }
    if header.wire_version != WIRE_VERSION {
        return Err(WeightsError::WireVersion { got: header.wire_version });
    }
    if header.run_tag != run_tag {
        return Err(WeightsError::RunTag { got: header.run_tag, expected: run_tag });
    }
    if header.blob_len != payload.len() as u64 {
        return Err(WeightsError::Length { header: header.blob_len, payload: payload.len() });
    }
    let got = crc32fast::hash(payload);
    if got != header.checksum {
        return Err(WeightsError::Checksum { got, expected: header.checksum });
    }
    Ok(())
}

/// Writes a blob of named sections.
pub fn encode_blob(sections: &[(&str, &[u8])]) -> Vec<u8> {
    let total: usize = sections.iter().map(|(name, data)| 2 + name.len() + 8 + data.len()).sum();
    let mut out = Vec::with_capacity(8 + total);
    out.extend_from_slice(BLOB_MAGIC);
    out.extend_from_slice(&(sections.len() as u32).to_le_bytes());
    for (name, data) in sections {
        out.extend_from_slice(&(name.len() as u16).to_le_bytes());
        out.extend_from_slice(name.as_bytes());
        out.extend_from_slice(&(data.len() as u64).to_le_bytes());
        out.extend_from_slice(data);
    }
    out
}

/// The sections of a blob, borrowed from it, in order.
#[derive(Debug)]
pub struct Blob<'a> {
    sections: Vec<(&'a str, &'a [u8])>,
}

impl<'a> Blob<'a> {
    /// Parses a blob, checking every length before it reads.
    pub fn parse(bytes: &'a [u8]) -> Result<Self, WeightsError> {
        let mut rest = bytes;
        let mut take = |n: usize| -> Result<&'a [u8], WeightsError> {
            if rest.len() < n {
                return Err(WeightsError::Blob("truncated"));
            }
            let (head, tail) = rest.split_at(n);
            rest = tail;
            Ok(head)
        };
        if take(4)? != BLOB_MAGIC {
            return Err(WeightsError::Blob("bad blob magic"));
        }
        let count = u32::from_le_bytes(take(4)?.try_into().expect("4 bytes should make a u32"));
        if count > 1024 {
            return Err(WeightsError::Blob("too many sections"));
        }
        let mut sections = Vec::with_capacity(count as usize);
        for _ in 0..count {
            let name_len = u16::from_le_bytes(take(2)?.try_into().expect("2 bytes should make a u16"));
            let name = std::str::from_utf8(take(name_len as usize)?).map_err(|_| WeightsError::Blob("section name is not utf-8"))?;
            let data_len = u64::from_le_bytes(take(8)?.try_into().expect("8 bytes should make a u64"));
            let data_len = usize::try_from(data_len).map_err(|_| WeightsError::Blob("section too large"))?;
            sections.push((name, take(data_len)?));
        }
        if !rest.is_empty() {
            return Err(WeightsError::Blob("trailing bytes"));
        }
        Ok(Self { sections })
    }

    /// The data of section `name`.
    pub fn section(&self, name: &str) -> Result<&'a [u8], WeightsError> {
        self.sections.iter().find(|(n, _)| *n == name).map(|(_, data)| *data).ok_or_else(|| WeightsError::MissingSection(name.to_string()))
    }
}

/// Little-endian f32 bytes of `values`.
pub fn f32s_to_bytes(values: &[f32]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

/// `values` from little-endian f32 bytes; fails on a length that is not a multiple of 4
/// or on a non-finite value.
pub fn f32s_from_bytes(bytes: &[u8]) -> Result<Vec<f32>, WeightsError> {
    if !bytes.len().is_multiple_of(4) {
        return Err(WeightsError::Blob("f32 section length is not a multiple of 4"));
    }
    let values: Vec<f32> = bytes.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
    if values.iter().any(|v| !v.is_finite()) {
        return Err(WeightsError::Blob("non-finite value in an f32 section"));
    }
    Ok(values)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_relay_bytes_of_a_weights_header_round_trip() {
        let blob = encode_blob(&[("policy", b"burnpack bytes")]);
        let mut header = weights_header(7, 3, 1000, FINAL, &blob);
        header.reserved = 0xdead_beef;
        let bytes = header.to_le_bytes();
        assert_eq!(WeightsHeader::from_le_bytes(&bytes), Ok(header));
        assert_eq!(validate(&WeightsHeader::from_le_bytes(&bytes).unwrap(), &blob, 7), Ok(()));
        assert!(WeightsHeader::from_le_bytes(&bytes[1..]).unwrap_err().contains("47 bytes"));
    }

    #[test]
    fn blob_round_trips_and_header_validates() {
        let norm = f32s_to_bytes(&[1.0, 2.5, -3.0]);
        let blob = encode_blob(&[("policy", b"burnpack bytes"), ("obs_norm", &norm)]);
        let header = weights_header(7, 3, 1000, 0, &blob);
        assert_eq!(validate(&header, &blob, 7), Ok(()));
        let parsed = Blob::parse(&blob).unwrap();
        assert_eq!(parsed.section("policy").unwrap(), b"burnpack bytes");
        assert_eq!(f32s_from_bytes(parsed.section("obs_norm").unwrap()).unwrap(), vec![1.0, 2.5, -3.0]);
        assert!(matches!(parsed.section("value"), Err(WeightsError::MissingSection(_))));
    }

    #[test]
    fn corrupt_frames_are_refused() {
        let blob = encode_blob(&[("policy", &[1, 2, 3])]);
        let header = weights_header(7, 3, 1000, 0, &blob);
        assert!(matches!(validate(&header, &blob, 8), Err(WeightsError::RunTag { .. })));
        assert!(matches!(validate(&WeightsHeader { magic: 1, ..header }, &blob, 7), Err(WeightsError::BadMagic(1))));
        assert!(matches!(validate(&WeightsHeader { wire_version: 0, ..header }, &blob, 7), Err(WeightsError::WireVersion { .. })));
        assert!(matches!(validate(&header, &blob[1..], 7), Err(WeightsError::Length { .. })));
        let mut flipped = blob.clone();
        flipped[10] ^= 1;
        assert!(matches!(validate(&header, &flipped, 7), Err(WeightsError::Checksum { .. })));
        for cut in 0..blob.len() {
            assert!(Blob::parse(&blob[..cut]).is_err(), "blob cut at {cut} should not parse");
        }
        assert!(Blob::parse(&[blob.clone(), vec![0]].concat()).is_err());
        assert!(f32s_from_bytes(&[0, 0, 0]).is_err());
        assert!(f32s_from_bytes(&f32s_to_bytes(&[f32::NAN])).is_err());
    }
}
