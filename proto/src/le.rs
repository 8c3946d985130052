//! Fixed-size little-endian headers, field by field in declaration order: the one way the
//! segment and weight headers are written and read where they cross a network.

/// Writes fields into a header of `N` bytes.
pub struct Writer<const N: usize> {
    out: [u8; N],
    at: usize,
}

impl<const N: usize> Default for Writer<N> {
    fn default() -> Self {
        Self { out: [0; N], at: 0 }
    }
}

impl<const N: usize> Writer<N> {
    /// Appends one field's little-endian bytes.
    pub fn put(mut self, bytes: &[u8]) -> Self {
        self.out[self.at..self.at + bytes.len()].copy_from_slice(bytes);
        self.at += bytes.len();
        self
    }

    /// The header; every byte must have been written.
    pub fn finish(self) -> [u8; N] {
        assert_eq!(self.at, N, "a header's fields fill its {N} bytes");
        self.out
    }
}

/// Reads fields from a header of exactly `N` bytes.
pub struct Reader<'a, const N: usize> {
    bytes: &'a [u8; N],
    at: usize,
}

impl<'a, const N: usize> Reader<'a, N> {
    /// A reader of `bytes`; any other length than `N` is refused, naming `what`.
    pub fn new(bytes: &'a [u8], what: &str) -> Result<Self, String> {
        let bytes = bytes.try_into().map_err(|_| format!("{what}: {} bytes, expected {N}", bytes.len()))?;
        Ok(Self { bytes, at: 0 })
    }

    fn take<const M: usize>(&mut self) -> [u8; M] {
        let field = self.bytes[self.at..self.at + M].try_into().expect("a field within the header");
        self.at += M;
        field
    }

    pub fn u16(&mut self) -> u16 {
        u16::from_le_bytes(self.take())
    }

    pub fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }

    pub fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_round_trip_in_order_and_a_wrong_length_is_refused() {
        let bytes = Writer::<14>::default().put(&7u16.to_le_bytes()).put(&9u32.to_le_bytes()).put(&u64::MAX.to_le_bytes()).finish();
        assert_eq!(&bytes[..2], &[7, 0]);
        let mut reader = Reader::<14>::new(&bytes, "header").unwrap();
        assert_eq!((reader.u16(), reader.u32(), reader.u64()), (7, 9, u64::MAX));
        assert_eq!(Reader::<14>::new(&bytes[..13], "header").err().unwrap(), "header: 13 bytes, expected 14");
    }
}
