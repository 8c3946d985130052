//! A small, strict reader and writer of the safetensors format (what Python's
//! `safetensors.numpy` reads): an 8-byte little-endian header length, a JSON header
//! naming each tensor's dtype, shape and byte range, then the raw little-endian data.
//!
//! The reader validates everything before it hands out a slice: header length, JSON,
//! dtypes, that each byte range matches its shape and lies in the file, and that the
//! ranges tile the data without gaps or overlaps. A truncated or corrupt file is an
//! error naming what is wrong, never a panic.

use std::collections::BTreeMap;

use serde_json::{Map, Value, json};
use thiserror::Error;

#[derive(Debug, Error, PartialEq)]
pub enum SafetensorsError {
    #[error("file is {0} bytes, shorter than the 8-byte header length")]
    TooShort(usize),
    #[error("header length {header} exceeds the file's remaining {available} bytes")]
    HeaderLength { header: u64, available: usize },
    #[error("header is not valid JSON: {0}")]
    HeaderJson(String),
    #[error("tensor {name:?}: {reason}")]
    Tensor { name: String, reason: String },
    #[error("tensor byte ranges do not tile the {0}-byte data section")]
    Tiling(usize),
    #[error("no tensor {0:?}")]
    Missing(String),
}

/// Element types used by Praxis datasets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dtype {
    F32,
    I64,
    U64,
    I32,
    U8,
}

impl Dtype {
    fn name(self) -> &'static str {
        match self {
            Self::F32 => "F32",
            Self::I64 => "I64",
            Self::U64 => "U64",
            Self::I32 => "I32",
            Self::U8 => "U8",
        }
    }

    fn from_name(name: &str) -> Option<Self> {
        [Self::F32, Self::I64, Self::U64, Self::I32, Self::U8].into_iter().find(|d| d.name() == name)
    }

    pub fn size(self) -> usize {
        match self {
            Self::F32 | Self::I32 => 4,
            Self::I64 | Self::U64 => 8,
            Self::U8 => 1,
        }
    }
}

/// A tensor to write: dtype, shape and its little-endian bytes.
pub struct TensorBytes {
    pub dtype: Dtype,
    pub shape: Vec<usize>,
    pub data: Vec<u8>,
}

impl TensorBytes {
    pub fn f32(shape: Vec<usize>, values: &[f32]) -> Self {
        Self { dtype: Dtype::F32, shape, data: values.iter().flat_map(|v| v.to_le_bytes()).collect() }
    }
    pub fn i64(values: &[i64]) -> Self {
        Self { dtype: Dtype::I64, shape: vec![values.len()], data: values.iter().flat_map(|v| v.to_le_bytes()).collect() }
    }
    pub fn u64(values: &[u64]) -> Self {
        Self { dtype: Dtype::U64, shape: vec![values.len()], data: values.iter().flat_map(|v| v.to_le_bytes()).collect() }
    }
    pub fn i32(values: &[i32]) -> Self {
        Self { dtype: Dtype::I32, shape: vec![values.len()], data: values.iter().flat_map(|v| v.to_le_bytes()).collect() }
    }
    pub fn u8(values: &[u8]) -> Self {
        Self { dtype: Dtype::U8, shape: vec![values.len()], data: values.to_vec() }
    }
}

/// Serialises named tensors (in name order) with string metadata.
pub fn write(tensors: &BTreeMap<String, TensorBytes>, metadata: &BTreeMap<String, String>) -> Vec<u8> {
    let mut header = Map::new();
    if !metadata.is_empty() {
        header.insert("__metadata__".into(), json!(metadata));
    }
    let mut offset = 0usize;
    for (name, tensor) in tensors {
        let end = offset + tensor.data.len();
        header.insert(name.clone(), json!({"dtype": tensor.dtype.name(), "shape": tensor.shape, "data_offsets": [offset, end]}));
        offset = end;
    }
    let mut header_bytes = serde_json::to_vec(&Value::Object(header)).expect("a header should serialise");
    while !header_bytes.len().is_multiple_of(8) {
        header_bytes.push(b' ');
    }
    let mut out = Vec::with_capacity(8 + header_bytes.len() + offset);
    out.extend_from_slice(&(header_bytes.len() as u64).to_le_bytes());
    out.extend_from_slice(&header_bytes);
    for tensor in tensors.values() {
        out.extend_from_slice(&tensor.data);
    }
    out
}

/// A parsed file: tensors borrow from its bytes.
#[derive(Debug)]
pub struct Tensors<'a> {
    tensors: BTreeMap<String, (Dtype, Vec<usize>, &'a [u8])>,
    pub metadata: BTreeMap<String, String>,
}

impl<'a> Tensors<'a> {
    pub fn parse(bytes: &'a [u8]) -> Result<Self, SafetensorsError> {
        if bytes.len() < 8 {
            return Err(SafetensorsError::TooShort(bytes.len()));
        }
        let header_len = u64::from_le_bytes(bytes[..8].try_into().expect("8 bytes"));
        let available = bytes.len() - 8;
        if header_len > available as u64 {
            return Err(SafetensorsError::HeaderLength { header: header_len, available });
        }
        let header_end = 8 + header_len as usize;
        let header: Value = serde_json::from_slice(&bytes[8..header_end]).map_err(|e| SafetensorsError::HeaderJson(e.to_string()))?;
        let Value::Object(header) = header else { return Err(SafetensorsError::HeaderJson("not an object".into())) };
        let data = &bytes[header_end..];
        let mut metadata = BTreeMap::new();
        let mut tensors = BTreeMap::new();
        let mut ranges = Vec::new();
        for (name, entry) in header {
            if name == "__metadata__" {
                if let Value::Object(map) = entry {
                    for (k, v) in map {
                        metadata.insert(k, v.as_str().unwrap_or_default().to_string());
                    }
                }
                continue;
            }
            let fail = |reason: &str| SafetensorsError::Tensor { name: name.clone(), reason: reason.to_string() };
            let dtype = entry["dtype"].as_str().and_then(Dtype::from_name).ok_or_else(|| fail("unknown or missing dtype"))?;
            let shape: Vec<usize> = entry["shape"]
                .as_array()
                .ok_or_else(|| fail("missing shape"))?
                .iter()
                .map(|d| d.as_u64().map(|d| d as usize))
                .collect::<Option<_>>()
                .ok_or_else(|| fail("shape is not a list of sizes"))?;
            let offsets = entry["data_offsets"].as_array().ok_or_else(|| fail("missing data_offsets"))?;
            let (Some(begin), Some(end)) = (offsets.first().and_then(Value::as_u64), offsets.get(1).and_then(Value::as_u64)) else {
                return Err(fail("data_offsets is not [begin, end]"));
            };
            let elements = shape.iter().try_fold(1usize, |acc, &d| acc.checked_mul(d)).ok_or_else(|| fail("shape overflows"))?;
            let expected = elements.checked_mul(dtype.size()).ok_or_else(|| fail("shape overflows"))?;
            if end < begin || end - begin != expected as u64 {
                return Err(fail(&format!("byte range {begin}..{end} does not hold shape {shape:?} of {}", dtype.name())));
            }
            if end > data.len() as u64 {
                return Err(fail(&format!("byte range {begin}..{end} runs past the {}-byte data (truncated file?)", data.len())));
            }
            ranges.push((begin as usize, end as usize));
            tensors.insert(name, (dtype, shape, &data[begin as usize..end as usize]));
        }
        ranges.sort_unstable();
        let mut next = 0;
        for (begin, end) in ranges {
            if begin != next {
                return Err(SafetensorsError::Tiling(data.len()));
            }
            next = end;
        }
        if next != data.len() {
            return Err(SafetensorsError::Tiling(data.len()));
        }
        Ok(Self { tensors, metadata })
    }

    fn get(&self, name: &str, dtype: Dtype) -> Result<(&[usize], &'a [u8]), SafetensorsError> {
        let (found, shape, bytes) = self.tensors.get(name).ok_or_else(|| SafetensorsError::Missing(name.into()))?;
        if *found != dtype {
            return Err(SafetensorsError::Tensor {
                name: name.into(),
                reason: format!("dtype {}, expected {}", found.name(), dtype.name()),
            });
        }
        Ok((shape, bytes))
    }

    pub fn shape(&self, name: &str) -> Option<&[usize]> {
        self.tensors.get(name).map(|(_, shape, _)| shape.as_slice())
    }

    pub fn f32(&self, name: &str) -> Result<Vec<f32>, SafetensorsError> {
        let (_, bytes) = self.get(name, Dtype::F32)?;
        Ok(bytes.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect())
    }

    pub fn i64(&self, name: &str) -> Result<Vec<i64>, SafetensorsError> {
        let (_, bytes) = self.get(name, Dtype::I64)?;
        Ok(bytes.chunks_exact(8).map(|c| i64::from_le_bytes(c.try_into().expect("8 bytes"))).collect())
    }

    pub fn u64(&self, name: &str) -> Result<Vec<u64>, SafetensorsError> {
        let (_, bytes) = self.get(name, Dtype::U64)?;
        Ok(bytes.chunks_exact(8).map(|c| u64::from_le_bytes(c.try_into().expect("8 bytes"))).collect())
    }

    pub fn i32(&self, name: &str) -> Result<Vec<i32>, SafetensorsError> {
        let (_, bytes) = self.get(name, Dtype::I32)?;
        Ok(bytes.chunks_exact(4).map(|c| i32::from_le_bytes(c.try_into().expect("4 bytes"))).collect())
    }

    pub fn u8(&self, name: &str) -> Result<Vec<u8>, SafetensorsError> {
        Ok(self.get(name, Dtype::U8)?.1.to_vec())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Vec<u8> {
        let mut tensors = BTreeMap::new();
        tensors.insert("a".to_string(), TensorBytes::f32(vec![2, 3], &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]));
        tensors.insert("b".to_string(), TensorBytes::i64(&[7, -8]));
        tensors.insert("c".to_string(), TensorBytes::u8(&[1, 0, 1]));
        let metadata = BTreeMap::from([("dataset".to_string(), "block".to_string())]);
        write(&tensors, &metadata)
    }

    #[test]
    fn tensors_round_trip() {
        let bytes = sample();
        let parsed = Tensors::parse(&bytes).unwrap();
        assert_eq!(parsed.shape("a"), Some(&[2, 3][..]));
        assert_eq!(parsed.f32("a").unwrap(), vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        assert_eq!(parsed.i64("b").unwrap(), vec![7, -8]);
        assert_eq!(parsed.u8("c").unwrap(), vec![1, 0, 1]);
        assert_eq!(parsed.metadata["dataset"], "block");
        assert!(matches!(parsed.f32("b"), Err(SafetensorsError::Tensor { .. })));
        assert!(matches!(parsed.f32("zz"), Err(SafetensorsError::Missing(_))));
        let header_len = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
        assert_eq!((8 + header_len) % 8, 0, "data starts 8-byte aligned");
    }

    #[test]
    fn every_truncation_and_corruption_is_an_error() {
        let bytes = sample();
        for cut in 0..bytes.len() {
            assert!(Tensors::parse(&bytes[..cut]).is_err(), "a file cut at {cut} bytes should be refused");
        }
        let mut long = bytes.clone();
        long.push(0);
        assert!(matches!(Tensors::parse(&long), Err(SafetensorsError::Tiling(_))));
        let mut huge = bytes.clone();
        huge[..8].copy_from_slice(&u64::MAX.to_le_bytes());
        assert!(matches!(Tensors::parse(&huge), Err(SafetensorsError::HeaderLength { .. })));
        let mut garbled = bytes.clone();
        garbled[9] = b'#';
        assert!(matches!(Tensors::parse(&garbled), Err(SafetensorsError::HeaderJson(_))));
    }
}
