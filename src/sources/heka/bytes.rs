//! Byte-order-aware views over record bytes.
//!
//! Every Patchmaster record is read through a [`Record`]: a slice holding exactly the bytes
//! the file stores for that record (its level size from the tree header) and the byte order
//! decided once for the whole tree. Field accessors take the offset named in the layout
//! modules. A field that lies past the end of a shorter (older) record reads as zero, which
//! is what HEKA's `FileFormat.txt` prescribes ("if the file record is shorter than your
//! struct, zero-fill"); fields beyond the structs we know are simply never read.

/// Byte order of a tree, of the bundle header, or of one trace's samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ByteOrder {
    /// Least significant byte first (Windows and Intel Mac writers).
    Little,
    /// Most significant byte first (PowerPC Mac writers).
    Big,
}

impl ByteOrder {
    /// Reads `N` bytes as a little- or big-endian number's byte array in native order.
    fn arrange<const N: usize>(self, mut raw: [u8; N]) -> [u8; N] {
        let native_little = cfg!(target_endian = "little");
        let file_little = self == ByteOrder::Little;
        if native_little != file_little {
            raw.reverse();
        }
        raw
    }

    /// Decodes an `i32`.
    pub fn i32(self, raw: [u8; 4]) -> i32 {
        i32::from_ne_bytes(self.arrange(raw))
    }

    /// Decodes a `u32`.
    pub fn u32(self, raw: [u8; 4]) -> u32 {
        u32::from_ne_bytes(self.arrange(raw))
    }

    /// Decodes an `i16`.
    pub fn i16(self, raw: [u8; 2]) -> i16 {
        i16::from_ne_bytes(self.arrange(raw))
    }

    /// Decodes a `u16`.
    pub fn u16(self, raw: [u8; 2]) -> u16 {
        u16::from_ne_bytes(self.arrange(raw))
    }

    /// Decodes an `f32`.
    pub fn f32(self, raw: [u8; 4]) -> f32 {
        f32::from_ne_bytes(self.arrange(raw))
    }

    /// Decodes an `f64`.
    pub fn f64(self, raw: [u8; 8]) -> f64 {
        f64::from_ne_bytes(self.arrange(raw))
    }
}

/// A view over one record's bytes, in a known byte order.
#[derive(Debug, Clone, Copy)]
pub struct Record<'a> {
    bytes: &'a [u8],
    order: ByteOrder,
}

impl<'a> Record<'a> {
    /// A view over `bytes` (exactly the record as stored) in `order`.
    pub fn new(bytes: &'a [u8], order: ByteOrder) -> Self {
        Record { bytes, order }
    }

    /// The record's byte order.
    pub fn order(&self) -> ByteOrder {
        self.order
    }

    /// The number of bytes the file stores for this record.
    pub fn len(&self) -> usize {
        self.bytes.len()
    }

    /// Whether the record stores no bytes at all.
    pub fn is_empty(&self) -> bool {
        self.bytes.is_empty()
    }

    /// Whether the stored record reaches up to (and including) byte `end - 1`.
    pub fn has(&self, end: usize) -> bool {
        self.bytes.len() >= end
    }

    /// A view of `len` bytes at `offset` inside this record, when the record holds them all.
    pub fn sub(&self, offset: usize, len: usize) -> Option<Record<'a>> {
        let end = offset.checked_add(len)?;
        self.bytes
            .get(offset..end)
            .map(|b| Record::new(b, self.order))
    }

    /// `N` bytes at `offset`, zero-filled where the record is shorter.
    fn raw<const N: usize>(&self, offset: usize) -> [u8; N] {
        let mut out = [0u8; N];
        if let Some(avail) = self.bytes.get(offset..) {
            let n = avail.len().min(N);
            out[..n].copy_from_slice(&avail[..n]);
        }
        out
    }

    /// A `u8` field.
    pub fn u8(&self, offset: usize) -> u8 {
        self.raw::<1>(offset)[0]
    }

    /// An `i16` field.
    pub fn i16(&self, offset: usize) -> i16 {
        self.order.i16(self.raw(offset))
    }

    /// A `u16` field.
    pub fn u16(&self, offset: usize) -> u16 {
        self.order.u16(self.raw(offset))
    }

    /// An `i32` field.
    pub fn i32(&self, offset: usize) -> i32 {
        self.order.i32(self.raw(offset))
    }

    /// A `u32` field.
    pub fn u32(&self, offset: usize) -> u32 {
        self.order.u32(self.raw(offset))
    }

    /// An `f64` (LONGREAL) field.
    pub fn f64(&self, offset: usize) -> f64 {
        self.order.f64(self.raw(offset))
    }

    /// A fixed-size, NUL-padded string field of `len` bytes: text up to the first NUL,
    /// bytes outside ASCII/UTF-8 replaced, surrounding whitespace trimmed.
    pub fn string(&self, offset: usize, len: usize) -> String {
        let start = offset.min(self.bytes.len());
        let end = offset.saturating_add(len).min(self.bytes.len());
        let field = &self.bytes[start..end];
        let text = field.split(|&b| b == 0).next().unwrap_or(&[]);
        String::from_utf8_lossy(text).trim().to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_both_orders_and_zero_fills_short_records() {
        let bytes = [0x01, 0x02, 0x03, 0x04];
        let le = Record::new(&bytes, ByteOrder::Little);
        let be = Record::new(&bytes, ByteOrder::Big);
        assert_eq!(le.i32(0), 0x0403_0201);
        assert_eq!(be.i32(0), 0x0102_0304);
        assert_eq!(le.u16(2), 0x0403);
        assert_eq!(be.u16(2), 0x0304);
        // Past the end: zero-filled, partially or wholly.
        assert_eq!(le.i32(2), 0x0000_0403);
        assert_eq!(be.i32(2), 0x0304_0000);
        assert_eq!(le.f64(100), 0.0);
        assert_eq!(le.u8(4), 0);
        let f = 1.5f64.to_be_bytes();
        assert_eq!(Record::new(&f, ByteOrder::Big).f64(0), 1.5);
    }

    #[test]
    fn strings_stop_at_nul_and_never_overrun() {
        let bytes = b"I-mon\0junk";
        let r = Record::new(bytes, ByteOrder::Little);
        assert_eq!(r.string(0, 10), "I-mon");
        assert_eq!(r.string(6, 100), "junk");
        assert_eq!(r.string(50, 8), "");
    }
}
