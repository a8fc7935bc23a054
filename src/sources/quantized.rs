//! Samples a file stores as integers times a scale (Patchmaster's int16 × `TrDataScaler`,
//! plus the zero level when the reader applies it), so that a writer can store the
//! integers and the scale instead of the f64 values and still give back every value bit
//! for bit.

/// Width of the stored integers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum IntegerWidth {
    /// 16-bit signed.
    I16,
    /// 32-bit signed.
    I32,
}

/// How a reader turned a trace's stored integers into its f64 samples:
/// `value = raw × scale`, then `+ offset` when `offset` is not zero (the order and the
/// skip are the reader's, so [`Quantization::value`] reproduces its samples exactly; NWB's
/// `data × conversion + offset` computes the same numbers).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quantization {
    /// Width of the integers in the file.
    pub width: IntegerWidth,
    /// Factor from integer to the trace's unit.
    pub scale: f64,
    /// Level added after scaling (0: none).
    pub offset: f64,
}

/// How every trace of a recording stores its samples, indexed like the recording: cell,
/// series, sweep, trace (`None`: not integers).
pub type SampleStorage = Vec<Vec<Vec<Vec<Option<Quantization>>>>>;

/// Integers of one width.
#[derive(Debug, Clone, PartialEq)]
pub enum Integers {
    /// 16-bit.
    I16(Vec<i16>),
    /// 32-bit.
    I32(Vec<i32>),
}

impl Quantization {
    /// The sample value of the integer `raw`.
    pub fn value(&self, raw: f64) -> f64 {
        let v = raw * self.scale;
        if self.offset != 0.0 {
            v + self.offset
        } else {
            v
        }
    }

    /// The integers whose [`Quantization::value`]s are `samples` bit for bit, or `None`
    /// when some sample is not such a value (another reader setting, a trace rescaled
    /// after reading): then the samples must be stored as they are.
    pub fn integers(&self, samples: &[f64]) -> Option<Integers> {
        if !(self.scale.is_finite() && self.scale != 0.0 && self.offset.is_finite()) {
            return None;
        }
        let (lo, hi) = match self.width {
            IntegerWidth::I16 => (f64::from(i16::MIN), f64::from(i16::MAX)),
            IntegerWidth::I32 => (f64::from(i32::MIN), f64::from(i32::MAX)),
        };
        let raw = |v: f64| -> Option<f64> {
            let r = ((v - self.offset) / self.scale).round();
            (r >= lo && r <= hi && self.value(r).to_bits() == v.to_bits()).then_some(r)
        };
        match self.width {
            IntegerWidth::I16 => samples
                .iter()
                .map(|&v| raw(v).map(|r| r as i16))
                .collect::<Option<Vec<i16>>>()
                .map(Integers::I16),
            IntegerWidth::I32 => samples
                .iter()
                .map(|&v| raw(v).map(|r| r as i32))
                .collect::<Option<Vec<i32>>>()
                .map(Integers::I32),
        }
    }
}

/// The samples as f32 when every one of them is an f32 exactly (widening gives it back
/// bit for bit), else `None`.
pub fn exact_f32(samples: &[f64]) -> Option<Vec<f32>> {
    samples
        .iter()
        .map(|&v| {
            let f = v as f32;
            (f64::from(f).to_bits() == v.to_bits()).then_some(f)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integers_give_back_the_samples_bit_for_bit() {
        // Patchmaster's current scale (an f64 product per sample), zero level subtracted.
        let q = Quantization {
            width: IntegerWidth::I16,
            scale: 3.0517578125e-14 * 1.000_000_1,
            offset: -1.5e-12,
        };
        let raw: Vec<i16> = vec![-32768, -1, 0, 1, 12345, 32767];
        let samples: Vec<f64> = raw
            .iter()
            .map(|&r| f64::from(r) * q.scale - 1.5e-12)
            .collect();
        assert_eq!(q.integers(&samples), Some(Integers::I16(raw.clone())));
        // A sample between two codes, or out of range, is not quantized.
        let mut off = samples.clone();
        off[2] += q.scale * 0.25;
        assert_eq!(q.integers(&off), None);
        let big = [f64::from(i16::MAX) * q.scale * 2.0 - 1.5e-12];
        assert_eq!(q.integers(&big), None);
        // Without a zero level nothing is added (−0.0 stays −0.0, as the reader keeps it).
        let q0 = Quantization {
            width: IntegerWidth::I32,
            scale: -2.0e-3,
            offset: 0.0,
        };
        let s = [0.0 * -2.0e-3, 70000.0 * -2.0e-3];
        assert_eq!(q0.integers(&s), Some(Integers::I32(vec![0, 70000])));
        assert_eq!(q0.value(0.0).to_bits(), (-0.0f64).to_bits());
    }

    #[test]
    fn f32_only_when_exact() {
        assert_eq!(
            exact_f32(&[0.5, -3.0, 1e-3f32 as f64]),
            Some(vec![0.5, -3.0, 1e-3])
        );
        assert_eq!(exact_f32(&[0.1]), None);
    }
}
