//! Sample data of one trace: `TrDataPoints` values of `TrDataFormat` at byte `TrData` of
//! the bundle, contiguous or interleaved, scaled to SI.
//!
//! * Byte order from `TrDataKind` bit 0 (set ⇒ little-endian), as pyheka and
//!   load-heka-python do; the lab's importer and Stimfit use the bundle flag instead. They
//!   agree on every sample file.
//! * Interleaving (DataFile_v9 §3.2): when `TrInterleaveSize` > 0 the samples come in blocks
//!   of that many bytes, each block starting `TrInterleaveSkip` bytes after the previous
//!   block's start.
//! * Scaling: SI value = raw × `TrDataScaler` for every format (pyheka also scales floats;
//!   load-heka-python does not; every real file we have stores int16 where both agree).
//!   The zero level is applied by the caller (see [`super::ZeroLevel`]).

use super::Error;
use super::bytes::ByteOrder;

/// `TrDataFormat` codes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum DataFormat {
    /// 16-bit signed integers.
    Int16,
    /// 32-bit signed integers.
    Int32,
    /// 32-bit floats.
    Real32,
    /// 64-bit floats.
    Real64,
}

impl DataFormat {
    /// The format of a `TrDataFormat` code, if known.
    pub fn from_code(code: u8) -> Option<DataFormat> {
        match code {
            0 => Some(DataFormat::Int16),
            1 => Some(DataFormat::Int32),
            2 => Some(DataFormat::Real32),
            3 => Some(DataFormat::Real64),
            _ => None,
        }
    }

    /// The `TrDataFormat` code.
    pub fn code(self) -> u8 {
        match self {
            DataFormat::Int16 => 0,
            DataFormat::Int32 => 1,
            DataFormat::Real32 => 2,
            DataFormat::Real64 => 3,
        }
    }

    /// Bytes per sample.
    pub fn width(self) -> usize {
        match self {
            DataFormat::Int16 => 2,
            DataFormat::Int32 | DataFormat::Real32 => 4,
            DataFormat::Real64 => 8,
        }
    }

    fn decode(self, order: ByteOrder, b: &[u8]) -> f64 {
        match self {
            DataFormat::Int16 => f64::from(order.i16([b[0], b[1]])),
            DataFormat::Int32 => f64::from(order.i32([b[0], b[1], b[2], b[3]])),
            DataFormat::Real32 => f64::from(order.f32([b[0], b[1], b[2], b[3]])),
            DataFormat::Real64 => order.f64([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]),
        }
    }
}

/// Where and how one trace's samples are stored.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleLayout {
    /// Absolute offset of the first sample in the bundle.
    pub offset: usize,
    /// Number of samples.
    pub points: usize,
    /// Sample format.
    pub format: DataFormat,
    /// Sample byte order.
    pub order: ByteOrder,
    /// Interleave block size, bytes (0 = contiguous).
    pub interleave_size: usize,
    /// Distance from one block's start to the next one's, bytes.
    pub interleave_skip: usize,
    /// raw → SI factor.
    pub scaler: f64,
}

impl SampleLayout {
    /// The bytes of the file the samples occupy, from the first to one past the last.
    pub fn extent(&self) -> Option<usize> {
        let total = self.points.checked_mul(self.format.width())?;
        if self.interleave_size == 0 || total <= self.interleave_size {
            return self.offset.checked_add(total);
        }
        let blocks = total.div_ceil(self.interleave_size);
        let last = total - (blocks - 1) * self.interleave_size;
        self.offset
            .checked_add((blocks - 1).checked_mul(self.interleave_skip)?)?
            .checked_add(last)
    }

    /// Checks the layout against a file of `file_len` bytes; `at` names the trace.
    pub fn check(&self, file_len: usize, at: &str) -> Result<(), Error> {
        if self.interleave_size > 0
            && (!self.interleave_size.is_multiple_of(self.format.width())
                || self.interleave_skip < self.interleave_size)
        {
            {
                return Err(Error::BadField {
                    at: at.to_string(),
                    field: "TrInterleaveSize/TrInterleaveSkip",
                    found: format!("{} / {}", self.interleave_size, self.interleave_skip),
                    expected: format!(
                        "a block size that is a multiple of {} bytes and a skip ≥ the block size",
                        self.format.width()
                    ),
                });
            }
        }
        let remaining = file_len.saturating_sub(self.offset);
        match self.extent() {
            Some(end) if end <= file_len => Ok(()),
            _ => Err(Error::SamplesOutOfFile {
                at: at.to_string(),
                points: self.points,
                format: self.format,
                offset: self.offset,
                remaining,
            }),
        }
    }

    /// Decodes the samples from `file` (the whole bundle) and scales them. Call
    /// [`SampleLayout::check`] first; a layout that does not fit yields an error.
    pub fn decode(&self, file: &[u8], at: &str) -> Result<Vec<f64>, Error> {
        self.check(file.len(), at)?;
        let width = self.format.width();
        let mut out = Vec::with_capacity(self.points);
        let total = self.points * width;
        let block = if self.interleave_size == 0 {
            total.max(1)
        } else {
            self.interleave_size
        };
        let mut done = 0usize;
        let mut block_start = self.offset;
        while done < total {
            let n = block.min(total - done);
            let bytes = &file[block_start..block_start + n];
            self.decode_block(bytes, &mut out);
            done += n;
            block_start += self.interleave_skip;
        }
        Ok(out)
    }
}

impl SampleLayout {
    /// Appends the scaled samples of one contiguous block; the format and byte order are
    /// matched once per block, not per sample (the inner loops are what the bench measures).
    fn decode_block(&self, bytes: &[u8], out: &mut Vec<f64>) {
        let (order, scaler) = (self.order, self.scaler);
        match self.format {
            DataFormat::Int16 => out.extend(
                bytes
                    .chunks_exact(2)
                    .map(|b| f64::from(order.i16([b[0], b[1]])) * scaler),
            ),
            DataFormat::Int32 => out.extend(
                bytes
                    .chunks_exact(4)
                    .map(|b| f64::from(order.i32([b[0], b[1], b[2], b[3]])) * scaler),
            ),
            format => out.extend(
                bytes
                    .chunks_exact(format.width())
                    .map(|b| format.decode(order, b) * scaler),
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn all_formats_both_orders() {
        let cases: [(DataFormat, Vec<u8>, f64); 4] = [
            (DataFormat::Int16, (-3i16).to_be_bytes().to_vec(), -3.0),
            (DataFormat::Int32, 70000i32.to_be_bytes().to_vec(), 70000.0),
            (DataFormat::Real32, 1.25f32.to_be_bytes().to_vec(), 1.25),
            (DataFormat::Real64, (-2.5f64).to_be_bytes().to_vec(), -2.5),
        ];
        for (format, be, value) in cases {
            let mut le = be.clone();
            le.reverse();
            for (bytes, order) in [(be.clone(), ByteOrder::Big), (le, ByteOrder::Little)] {
                let layout = SampleLayout {
                    offset: 0,
                    points: 1,
                    format,
                    order,
                    interleave_size: 0,
                    interleave_skip: 0,
                    scaler: 2.0,
                };
                assert_eq!(
                    layout.decode(&bytes, "t").unwrap(),
                    vec![2.0 * value],
                    "{format:?}"
                );
            }
        }
    }

    #[test]
    fn interleaved_blocks() {
        // Two traces of int16 interleaved in 4-byte blocks: A0 A1 B0 B1 A2 A3 B2 B3 A4.
        let a: [i16; 5] = [1, 2, 3, 4, 5];
        let b: [i16; 4] = [-1, -2, -3, -4];
        let mut file = Vec::new();
        for k in 0..3 {
            for v in a.iter().skip(2 * k).take(2) {
                file.extend_from_slice(&v.to_le_bytes());
            }
            for v in b.iter().skip(2 * k).take(2) {
                file.extend_from_slice(&v.to_le_bytes());
            }
        }
        let layout = SampleLayout {
            offset: 0,
            points: 5,
            format: DataFormat::Int16,
            order: ByteOrder::Little,
            interleave_size: 4,
            interleave_skip: 8,
            scaler: 1.0,
        };
        assert_eq!(layout.extent(), Some(18));
        assert_eq!(
            layout.decode(&file, "t").unwrap(),
            vec![1.0, 2.0, 3.0, 4.0, 5.0]
        );
        let layout_b = SampleLayout {
            offset: 4,
            points: 4,
            ..layout
        };
        assert_eq!(
            layout_b.decode(&file, "t").unwrap(),
            vec![-1.0, -2.0, -3.0, -4.0]
        );
    }

    #[test]
    fn out_of_file_is_an_error_naming_the_counts() {
        let layout = SampleLayout {
            offset: 10,
            points: 9_000_000,
            format: DataFormat::Int16,
            order: ByteOrder::Little,
            interleave_size: 0,
            interleave_skip: 0,
            scaler: 1.0,
        };
        let err = layout
            .decode(&[0u8; 1210], ".pul series 2, sweep 4, trace 1")
            .unwrap_err();
        let text = err.to_string();
        assert!(text.contains("9000000 samples"), "{text}");
        assert!(text.contains("1200 bytes remain"), "{text}");
    }
}
