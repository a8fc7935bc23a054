//! How a TimeSeries' samples are stored: as the source quantized them (integers with NWB's
//! `conversion` and `offset`), else as f32 where that is exact, else as f64. Every choice
//! gives back the reader's f64 samples bit for bit through `data × conversion + offset`
//! (adding the offset only when it is not zero, as [`Quantization::value`] does).

use crate::sources::quantized::{Integers, Quantization, exact_f32};

/// A TimeSeries' `data`, in the type it is stored as.
#[derive(Debug, Clone, PartialEq)]
pub enum SampleData<'a> {
    /// f64, as the readers produce them (no copy).
    F64(&'a [f64]),
    /// f32, every value exact.
    F32(Vec<f32>),
    /// 16-bit integers (with a conversion).
    I16(Vec<i16>),
    /// 32-bit integers (with a conversion).
    I32(Vec<i32>),
}

impl SampleData<'_> {
    /// Number of samples.
    pub fn len(&self) -> usize {
        match self {
            SampleData::F64(v) => v.len(),
            SampleData::F32(v) => v.len(),
            SampleData::I16(v) => v.len(),
            SampleData::I32(v) => v.len(),
        }
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The index and value of the first non-finite sample, if any.
    pub fn first_non_finite(&self) -> Option<(usize, f64)> {
        let find = |v: &mut dyn Iterator<Item = f64>| v.enumerate().find(|(_, x)| !x.is_finite());
        match self {
            SampleData::F64(v) => find(&mut v.iter().copied()),
            SampleData::F32(v) => find(&mut v.iter().map(|&x| f64::from(x))),
            SampleData::I16(_) | SampleData::I32(_) => None,
        }
    }

    /// The stored type's name (`int16`, `int32`, `float32`, `float64`).
    pub fn type_name(&self) -> &'static str {
        match self {
            SampleData::F64(_) => "float64",
            SampleData::F32(_) => "float32",
            SampleData::I16(_) => "int16",
            SampleData::I32(_) => "int32",
        }
    }
}

/// Samples in their stored type with the `conversion` and `offset` that give the values
/// back.
#[derive(Debug, Clone, PartialEq)]
pub struct Stored<'a> {
    /// The data.
    pub data: SampleData<'a>,
    /// NWB `conversion`.
    pub conversion: f64,
    /// NWB `offset`.
    pub offset: f64,
}

/// The narrowest exact storage of `samples` (values in the trace's unit; `conversion`
/// beyond the quantization multiplies the unit, e.g. 1e-12 for pA data in amperes):
/// the source's integers when `quantization` reproduces every sample, else f32 when exact,
/// else the f64 samples themselves.
pub fn store<'a>(
    samples: &'a [f64],
    quantization: Option<&Quantization>,
    conversion: f64,
) -> Stored<'a> {
    if conversion == 1.0
        && let Some(q) = quantization
        && let Some(ints) = q.integers(samples)
    {
        return Stored {
            data: match ints {
                Integers::I16(v) => SampleData::I16(v),
                Integers::I32(v) => SampleData::I32(v),
            },
            conversion: q.scale,
            offset: q.offset,
        };
    }
    let data = match exact_f32(samples) {
        Some(v) if !samples.is_empty() => SampleData::F32(v),
        _ => SampleData::F64(samples),
    };
    Stored {
        data,
        conversion,
        offset: 0.0,
    }
}

/// A value read as `raw` (f64, converted by HDF5 from the stored type) → the sample:
/// `raw × conversion`, plus `offset` when it is not zero.
pub fn value(raw: f64, conversion: f64, offset: f64) -> f64 {
    let v = if conversion != 1.0 {
        raw * conversion
    } else {
        raw
    };
    if offset != 0.0 { v + offset } else { v }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sources::quantized::IntegerWidth;

    #[test]
    fn storage_is_the_narrowest_that_is_exact() {
        let q = Quantization {
            width: IntegerWidth::I16,
            scale: 1.0 / 3.0,
            offset: 0.25,
        };
        let samples: Vec<f64> = [-7.0f64, 0.0, 9.0].iter().map(|&r| q.value(r)).collect();
        let s = store(&samples, Some(&q), 1.0);
        assert_eq!(s.data, SampleData::I16(vec![-7, 0, 9]));
        let back: Vec<f64> = [-7.0, 0.0, 9.0]
            .iter()
            .map(|&r| value(r, s.conversion, s.offset))
            .collect();
        assert_eq!(
            back.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            samples.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
        // Not the quantization's values: f32 when exact, else f64.
        assert_eq!(
            store(&[0.5, 2.0], Some(&q), 1.0).data,
            SampleData::F32(vec![0.5, 2.0])
        );
        let odd = [0.1, 0.2];
        assert_eq!(store(&odd, Some(&q), 1.0).data, SampleData::F64(&odd));
        assert_eq!(store(&odd, None, 1e-12).conversion, 1e-12);
    }
}
