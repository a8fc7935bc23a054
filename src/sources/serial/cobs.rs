//! Consistent Overhead Byte Stuffing (Cheshire & Baker, 1999), the framing of the serial
//! stream: a packet is encoded so that it contains no 0x00 byte, and 0x00 ends each frame.
//!
//! The encoding splits the packet at its zero bytes; each run of at most 254 non-zero bytes
//! is preceded by a code byte `n` = run length + 1. A code of 0xFF means "254 bytes, no zero
//! follows"; any other code means "a zero follows" (except after the last run). The
//! overhead is at most one byte per 254 bytes plus one.

/// Largest encoded size of a packet of `len` bytes (without the 0x00 delimiter).
pub const fn max_encoded_len(len: usize) -> usize {
    len + len / 254 + 1
}

/// Appends the COBS encoding of `packet` to `out` (no delimiter).
pub fn encode(packet: &[u8], out: &mut Vec<u8>) {
    out.reserve(max_encoded_len(packet.len()));
    let mut code_at = out.len();
    out.push(0); // placeholder for the first code byte
    let mut code: u8 = 1;
    for (index, &byte) in packet.iter().enumerate() {
        if byte == 0 {
            out[code_at] = code;
            code_at = out.len();
            out.push(0);
            code = 1;
        } else {
            out.push(byte);
            code += 1;
            // A full run of 254 starts a new block only if more bytes follow.
            if code == 0xFF && index + 1 < packet.len() {
                out[code_at] = code;
                code_at = out.len();
                out.push(0);
                code = 1;
            }
        }
    }
    out[code_at] = code;
}

/// Why a frame is not valid COBS.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum CobsError {
    /// A 0x00 byte inside the frame (only the delimiter may be zero).
    #[error("COBS: zero byte inside the frame at offset {offset}")]
    ZeroInFrame {
        /// Offset of the zero byte within the frame.
        offset: usize,
    },
    /// A code byte announces a run that runs past the end of the frame.
    #[error(
        "COBS: code byte {code:#04x} at offset {offset} runs past the frame's end ({len} bytes)"
    )]
    Overrun {
        /// The code byte.
        code: u8,
        /// Its offset within the frame.
        offset: usize,
        /// The frame's length.
        len: usize,
    },
}

/// Decodes one frame (without its delimiter) into `out` (cleared first).
pub fn decode(frame: &[u8], out: &mut Vec<u8>) -> Result<(), CobsError> {
    out.clear();
    let mut i = 0;
    while i < frame.len() {
        let code = frame[i];
        if code == 0 {
            return Err(CobsError::ZeroInFrame { offset: i });
        }
        let run_end = i + code as usize;
        if run_end > frame.len() {
            return Err(CobsError::Overrun {
                code,
                offset: i,
                len: frame.len(),
            });
        }
        for (k, &byte) in frame[i + 1..run_end].iter().enumerate() {
            if byte == 0 {
                return Err(CobsError::ZeroInFrame { offset: i + 1 + k });
            }
            out.push(byte);
        }
        i = run_end;
        if code != 0xFF && i < frame.len() {
            out.push(0);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn enc(packet: &[u8]) -> Vec<u8> {
        let mut out = Vec::new();
        encode(packet, &mut out);
        out
    }

    /// The ten examples of Wikipedia's "Consistent Overhead Byte Stuffing" article.
    #[test]
    fn published_examples() {
        assert_eq!(enc(&[0x00]), [0x01, 0x01]);
        assert_eq!(enc(&[0x00, 0x00]), [0x01, 0x01, 0x01]);
        assert_eq!(enc(&[0x00, 0x11, 0x00]), [0x01, 0x02, 0x11, 0x01]);
        assert_eq!(
            enc(&[0x11, 0x22, 0x00, 0x33]),
            [0x03, 0x11, 0x22, 0x02, 0x33]
        );
        assert_eq!(
            enc(&[0x11, 0x22, 0x33, 0x44]),
            [0x05, 0x11, 0x22, 0x33, 0x44]
        );
        assert_eq!(
            enc(&[0x11, 0x00, 0x00, 0x00]),
            [0x02, 0x11, 0x01, 0x01, 0x01]
        );
        let run: Vec<u8> = (1..=254).collect();
        let mut expected = vec![0xFF];
        expected.extend(1..=254u8);
        assert_eq!(enc(&run), expected);
        let run: Vec<u8> = (0..=254).collect();
        let mut expected = vec![0x01, 0xFF];
        expected.extend(1..=254u8);
        assert_eq!(enc(&run), expected);
        let run: Vec<u8> = (1..=255).collect();
        let mut expected = vec![0xFF];
        expected.extend(1..=254u8);
        expected.extend([0x02, 0xFF]);
        assert_eq!(enc(&run), expected);
    }

    #[test]
    fn rejects_overrun_and_inner_zero() {
        let mut out = Vec::new();
        assert_eq!(
            decode(&[0x05, 0x11], &mut out),
            Err(CobsError::Overrun {
                code: 5,
                offset: 0,
                len: 2
            })
        );
        assert_eq!(
            decode(&[0x03, 0x11, 0x00], &mut out),
            Err(CobsError::ZeroInFrame { offset: 2 })
        );
    }

    proptest! {
        /// Our encoder agrees with the `cobs` crate's, and decoding inverts it.
        #[test]
        fn agrees_with_cobs_crate(packet in proptest::collection::vec(any::<u8>(), 0..1200)) {
            let ours = enc(&packet);
            prop_assert!(ours.len() <= max_encoded_len(packet.len()));
            prop_assert!(!ours.contains(&0));
            prop_assert_eq!(&ours, &cobs::encode_vec(&packet));
            let mut back = Vec::new();
            decode(&ours, &mut back).unwrap();
            prop_assert_eq!(back, packet);
        }
    }
}
