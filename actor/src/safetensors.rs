//! Datasets in the safetensors format (what Python's `safetensors.numpy` reads), through
//! the `safetensors` crate: it validates a file before handing out a view (header length,
//! JSON, dtypes, byte ranges that match their shapes and tile the data). This module adds
//! the typed, little-endian readers and writers of the element types Praxis stores, with
//! errors that name the tensor.

use std::collections::{BTreeMap, HashMap};

use safetensors::tensor::{Dtype, SafeTensorError, SafeTensors, TensorView};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum SafetensorsError {
    #[error("{0}{hint}", hint = hint(.0))]
    Format(#[from] SafeTensorError),
    #[error("tensor {name:?}: {reason}")]
    Tensor { name: String, reason: String },
    #[error("no tensor {0:?}")]
    Missing(String),
}

/// What a format error most likely means for a file on disk.
fn hint(error: &SafeTensorError) -> &'static str {
    match error {
        SafeTensorError::MetadataIncompleteBuffer | SafeTensorError::InvalidHeaderLength | SafeTensorError::HeaderTooSmall => {
            " (a truncated or overwritten file?)"
        }
        _ => "",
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

/// Serialises named tensors with string metadata (`__metadata__`).
pub fn write(tensors: &BTreeMap<String, TensorBytes>, metadata: &BTreeMap<String, String>) -> Result<Vec<u8>, SafetensorsError> {
    let mut views = Vec::with_capacity(tensors.len());
    for (name, tensor) in tensors {
        let view = TensorView::new(tensor.dtype, tensor.shape.clone(), &tensor.data)
            .map_err(|e| SafetensorsError::Tensor { name: name.clone(), reason: e.to_string() })?;
        views.push((name.as_str(), view));
    }
    let metadata: HashMap<String, String> = metadata.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
    let bytes = safetensors::serialize(views, (!metadata.is_empty()).then_some(metadata))?;
    Ok(canonical_header(bytes))
}

/// The file with its JSON header re-written with sorted keys: the crate serialises the
/// metadata from a `HashMap`, whose order changes from one call to the next, and a
/// dataset's bytes must not (they are compared and content-hashed). The header stays
/// padded with spaces to keep the data 8-byte aligned.
fn canonical_header(bytes: Vec<u8>) -> Vec<u8> {
    let n = u64::from_le_bytes(bytes[..8].try_into().expect("the crate writes an 8-byte length")) as usize;
    let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).expect("the crate writes a JSON header");
    // serde_json's map is a BTreeMap (no `preserve_order` in this build): keys come out sorted.
    let mut text = serde_json::to_vec(&header).expect("a JSON value serialises");
    text.resize(text.len().next_multiple_of(8), b' ');
    let mut out = Vec::with_capacity(8 + text.len() + bytes.len() - 8 - n);
    out.extend_from_slice(&(text.len() as u64).to_le_bytes());
    out.extend_from_slice(&text);
    out.extend_from_slice(&bytes[8 + n..]);
    out
}

/// A parsed, validated file: tensors borrow from its bytes.
#[derive(Debug)]
pub struct Tensors<'a> {
    file: SafeTensors<'a>,
    pub metadata: BTreeMap<String, String>,
}

impl<'a> Tensors<'a> {
    pub fn parse(bytes: &'a [u8]) -> Result<Self, SafetensorsError> {
        let (_, header) = SafeTensors::read_metadata(bytes)?;
        let metadata = header.metadata().clone().unwrap_or_default().into_iter().collect();
        Ok(Self { file: SafeTensors::deserialize(bytes)?, metadata })
    }

    fn get(&self, name: &str, dtype: Dtype) -> Result<TensorView<'a>, SafetensorsError> {
        let view = self.file.tensor(name).map_err(|_| SafetensorsError::Missing(name.into()))?;
        if view.dtype() != dtype {
            return Err(SafetensorsError::Tensor { name: name.into(), reason: format!("dtype {}, expected {dtype}", view.dtype()) });
        }
        Ok(view)
    }

    pub fn shape(&self, name: &str) -> Option<Vec<usize>> {
        self.file.tensor(name).ok().map(|view| view.shape().to_vec())
    }

    pub fn f32(&self, name: &str) -> Result<Vec<f32>, SafetensorsError> {
        Ok(self.get(name, Dtype::F32)?.data().chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes"))).collect())
    }

    pub fn i64(&self, name: &str) -> Result<Vec<i64>, SafetensorsError> {
        Ok(self.get(name, Dtype::I64)?.data().chunks_exact(8).map(|c| i64::from_le_bytes(c.try_into().expect("8 bytes"))).collect())
    }

    pub fn u64(&self, name: &str) -> Result<Vec<u64>, SafetensorsError> {
        Ok(self.get(name, Dtype::U64)?.data().chunks_exact(8).map(|c| u64::from_le_bytes(c.try_into().expect("8 bytes"))).collect())
    }

    pub fn i32(&self, name: &str) -> Result<Vec<i32>, SafetensorsError> {
        Ok(self.get(name, Dtype::I32)?.data().chunks_exact(4).map(|c| i32::from_le_bytes(c.try_into().expect("4 bytes"))).collect())
    }

    pub fn u8(&self, name: &str) -> Result<Vec<u8>, SafetensorsError> {
        Ok(self.get(name, Dtype::U8)?.data().to_vec())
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
        let metadata = BTreeMap::from([("dataset".to_string(), "block".to_string()), ("format".to_string(), "test-1".to_string())]);
        write(&tensors, &metadata).unwrap()
    }

    #[test]
    fn tensors_round_trip() {
        let bytes = sample();
        let parsed = Tensors::parse(&bytes).unwrap();
        assert_eq!(parsed.shape("a"), Some(vec![2, 3]));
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
    fn the_same_tensors_make_the_same_bytes_every_time() {
        // Two metadata keys: a HashMap's order differs between instances, the file must not.
        let first = sample();
        for _ in 0..32 {
            assert!(sample() == first, "a write differed from the first");
        }
        let header_len = u64::from_le_bytes(first[..8].try_into().unwrap()) as usize;
        let header = std::str::from_utf8(&first[8..8 + header_len]).unwrap();
        assert!(header.starts_with("{\"__metadata__\":{\"dataset\":\"block\",\"format\":"), "{header}");
    }

    #[test]
    fn every_truncation_and_corruption_is_an_error() {
        let bytes = sample();
        for cut in 0..bytes.len() {
            assert!(Tensors::parse(&bytes[..cut]).is_err(), "a file cut at {cut} bytes should be refused");
        }
        let mut long = bytes.clone();
        long.push(0);
        assert!(Tensors::parse(&long).is_err(), "trailing bytes the tensors do not cover");
        let mut huge = bytes.clone();
        huge[..8].copy_from_slice(&u64::MAX.to_le_bytes());
        assert!(Tensors::parse(&huge).is_err());
        let mut garbled = bytes.clone();
        garbled[9] = b'#';
        assert!(Tensors::parse(&garbled).unwrap_err().to_string().contains("JSON"));
        // A shape that does not match its bytes is refused when written, too.
        let bad = BTreeMap::from([("x".to_string(), TensorBytes { dtype: Dtype::F32, shape: vec![3], data: vec![0; 8] })]);
        assert!(write(&bad, &BTreeMap::new()).unwrap_err().to_string().contains("\"x\""));
    }
}
