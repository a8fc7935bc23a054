//! MCAP chunk records, checked and opened by wormtouch before any of their records is
//! parsed.
//!
//! The `mcap` crate (0.26) walks a chunk's inner records with unchecked arithmetic: an
//! uncompressed chunk whose inner record runs past the chunk's end overflows a subtraction
//! (found by `cargo fuzz run mcap_session`). So neither reader lets the crate open a chunk:
//! the streaming reader asks it for whole chunk records, the indexed reader reads them from
//! the file itself, and both hand them to [`open_chunk`], which
//!
//! * checks the chunk header against the record (every length inside the body);
//! * refuses a declared decompressed size above the record limit (64× the file, see
//!   `reader::record_limit`), and decompresses (zstd or lz4) streaming, never writing more
//!   than the declared size plus one byte, so a size that lies either way is caught without
//!   an allocation the file does not warrant;
//! * checks the records' CRC when the header has one;
//! * walks the inner records, each opcode + u64 length checked against the bytes left in
//!   the chunk and each body against [`check_lengths`], before the crate parses it.
//!
//! A failure is a [`ChunkError`] naming the chunk's file offset and what is wrong.

use std::io::Read;

use super::records::check_lengths;

/// Opcode of a Chunk record.
pub(crate) const CHUNK_OPCODE: u8 = 0x06;

/// Fixed part of a chunk header: start and end time, uncompressed size, CRC.
const FIXED_HEADER_LEN: usize = 8 + 8 + 8 + 4;

/// A chunk that failed the checks.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("chunk record at byte {offset}: {what}")]
pub struct ChunkError {
    /// File offset of the chunk record (its opcode byte).
    pub offset: u64,
    /// What is wrong.
    pub what: String,
}

/// The header fields of a chunk record and its (still compressed) records.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ChunkView<'a> {
    /// Earliest message log time, ns.
    pub message_start_time: u64,
    /// Latest message log time, ns.
    pub message_end_time: u64,
    /// Declared size of the decompressed records, bytes.
    pub uncompressed_size: u64,
    /// CRC-32 of the decompressed records (0: none).
    pub uncompressed_crc: u32,
    /// `""`, `"zstd"` or `"lz4"`.
    pub compression: &'a str,
    /// The records field as stored.
    pub records: &'a [u8],
}

/// Splits a chunk record body into its header and records field; an error when a length
/// field claims more than the body holds.
pub(crate) fn parse_chunk_header(body: &[u8]) -> Result<ChunkView<'_>, String> {
    let Some((fixed, rest)) = body.split_first_chunk::<FIXED_HEADER_LEN>() else {
        return Err(format!(
            "{} bytes, too short for a chunk header ({} bytes before the compression name)",
            body.len(),
            FIXED_HEADER_LEN
        ));
    };
    let word = |at: usize| {
        let mut b = [0u8; 8];
        b.copy_from_slice(&fixed[at..at + 8]);
        u64::from_le_bytes(b)
    };
    let mut crc = [0u8; 4];
    crc.copy_from_slice(&fixed[24..28]);
    let Some((name_len, rest)) = rest.split_first_chunk::<4>() else {
        return Err("the compression name's length is cut off".into());
    };
    let name_len = u32::from_le_bytes(*name_len) as usize;
    if name_len > rest.len() {
        return Err(format!(
            "the compression name claims {name_len} bytes, {} remain in the record",
            rest.len()
        ));
    }
    let (name, rest) = rest.split_at(name_len);
    let compression = std::str::from_utf8(name)
        .map_err(|_| format!("the compression name is not UTF-8: {name:02x?}"))?;
    let Some((records_len, rest)) = rest.split_first_chunk::<8>() else {
        return Err("the records field's length is cut off".into());
    };
    let records_len = u64::from_le_bytes(*records_len);
    if records_len > rest.len() as u64 {
        return Err(format!(
            "the records field claims {records_len} bytes, {} remain in the record",
            rest.len()
        ));
    }
    // Bytes after the records field are padding (allowed by the spec).
    Ok(ChunkView {
        message_start_time: word(0),
        message_end_time: word(8),
        uncompressed_size: word(16),
        uncompressed_crc: u32::from_le_bytes(crc),
        compression,
        records: &rest[..records_len as usize],
    })
}

/// Decompresses `view.records` into `scratch` (cleared first) and returns the records: the
/// stored bytes themselves for an uncompressed chunk. At most `limit` bytes are accepted;
/// the output must be exactly the declared size.
pub(crate) fn decompress<'a>(
    view: &ChunkView<'a>,
    limit: usize,
    scratch: &'a mut Vec<u8>,
) -> Result<&'a [u8], String> {
    let declared = view.uncompressed_size;
    if declared > limit as u64 {
        return Err(format!(
            "declares {declared} decompressed bytes, more than the {limit} this file may hold"
        ));
    }
    let declared = declared as usize;
    scratch.clear();
    match view.compression {
        "" => {
            if view.records.len() != declared {
                return Err(format!(
                    "uncompressed, but its header declares {declared} bytes of records and \
                     it holds {}",
                    view.records.len()
                ));
            }
            return Ok(view.records);
        }
        "zstd" => {
            let mut decoder = zstd::stream::read::Decoder::with_buffer(view.records)
                .map_err(|e| format!("zstd decoder: {e}"))?;
            // The window a frame may ask the decoder to allocate: what its encoder needs for
            // this much output (8 MiB at least, what any level up to 19 uses), not zstd's
            // default cap of 128 MiB.
            let window_log = (usize::BITS - declared.leading_zeros()).clamp(23, 27);
            decoder
                .window_log_max(window_log)
                .map_err(|e| format!("zstd decoder: {e}"))?;
            // One byte past the declared size shows a size that is too small.
            decoder
                .take(declared as u64 + 1)
                .read_to_end(scratch)
                .map_err(|e| {
                    format!(
                        "zstd data does not decode after {} bytes: {e}",
                        scratch.len()
                    )
                })?;
        }
        "lz4" => {
            let mut input = view.records;
            while !input.is_empty() && scratch.len() <= declared {
                let mut decoder =
                    lz4::Decoder::new(input).map_err(|e| format!("lz4 decoder: {e}"))?;
                let want = (declared + 1 - scratch.len()) as u64;
                let before = scratch.len();
                (&mut decoder)
                    .take(want)
                    .read_to_end(scratch)
                    .map_err(|e| {
                        format!(
                            "lz4 data does not decode after {} bytes: {e}",
                            scratch.len()
                        )
                    })?;
                let (rest, finished) = decoder.finish();
                if scratch.len() > declared {
                    break;
                }
                if finished.is_err() || (rest.len() == input.len() && scratch.len() == before) {
                    return Err(format!(
                        "lz4 frame cut off after {} decompressed bytes ({} of {} compressed \
                         bytes used)",
                        scratch.len(),
                        view.records.len() - rest.len(),
                        view.records.len()
                    ));
                }
                input = rest;
            }
        }
        other => {
            return Err(format!(
                "compression {other:?} is not supported (\"zstd\", \"lz4\" or none)"
            ));
        }
    }
    if scratch.len() != declared {
        let got = if scratch.len() > declared {
            "more than that".to_string()
        } else {
            format!("{} bytes", scratch.len())
        };
        return Err(format!(
            "{} chunk declares {declared} decompressed bytes and decompresses to {got}",
            view.compression
        ));
    }
    Ok(scratch)
}

/// One inner record of a chunk, framing checked.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct InnerRecord<'a> {
    /// Offset of its opcode byte within the decompressed records.
    pub at: usize,
    /// Opcode.
    pub opcode: u8,
    /// Body (without opcode and length).
    pub body: &'a [u8],
}

/// Walks the inner records of decompressed chunk `records`, calling `each` for every one
/// whose framing and length prefixes are sound; stops at the first that is not, or at the
/// first error from `each`.
pub(crate) fn walk_records<'a>(
    records: &'a [u8],
    mut each: impl FnMut(InnerRecord<'a>) -> Result<(), String>,
) -> Result<(), String> {
    let mut at = 0usize;
    let mut count = 0usize;
    while at < records.len() {
        let rest = &records[at..];
        let Some((&[opcode], tail)) = rest.split_first_chunk::<1>() else {
            unreachable!("rest is non-empty");
        };
        let Some((len, tail)) = tail.split_first_chunk::<8>() else {
            return Err(format!(
                "record {} at byte {at} of the records: {} bytes left, too few for an opcode \
                 and a length",
                count + 1,
                rest.len()
            ));
        };
        let len = u64::from_le_bytes(*len);
        if len > tail.len() as u64 {
            return Err(format!(
                "record {} (opcode 0x{opcode:02x}) at byte {at} of the records claims {len} \
                 bytes, {} remain in the chunk",
                count + 1,
                tail.len()
            ));
        }
        let body = &tail[..len as usize];
        match opcode {
            0x01 | 0x02 | CHUNK_OPCODE | 0x0F => {
                return Err(format!(
                    "record {} at byte {at} of the records has opcode 0x{opcode:02x}, which \
                     cannot appear inside a chunk",
                    count + 1
                ));
            }
            _ => {}
        }
        if let Err(claim) = check_lengths(opcode, body) {
            return Err(format!(
                "record {} (opcode 0x{opcode:02x}) at byte {at} of the records has a field \
                 claiming {claim} bytes in a {len}-byte record",
                count + 1
            ));
        }
        each(InnerRecord { at, opcode, body })?;
        count += 1;
        at += 9 + len as usize;
    }
    Ok(())
}

/// Checks and opens the chunk record at file offset `offset` with body `body`: header,
/// decompression (at most `limit` bytes), CRC and the framing of every inner record, which
/// `each` then receives in order. Every failure names the chunk.
pub(crate) fn open_chunk<'a>(
    offset: u64,
    body: &'a [u8],
    limit: usize,
    scratch: &'a mut Vec<u8>,
    each: impl FnMut(InnerRecord<'a>) -> Result<(), String>,
) -> Result<ChunkView<'a>, ChunkError> {
    let fail = |what: String| ChunkError { offset, what };
    let view = parse_chunk_header(body).map_err(fail)?;
    let records = decompress(&view, limit, scratch).map_err(fail)?;
    if view.uncompressed_crc != 0 {
        let crc = crc32fast::hash(records);
        if crc != view.uncompressed_crc {
            return Err(fail(format!(
                "CRC of the decompressed records is {crc:08x}, the header says {:08x}",
                view.uncompressed_crc
            )));
        }
    }
    walk_records(records, each).map_err(fail)?;
    Ok(view)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A chunk body: header fields, compression name, records field, then `padding` bytes.
    pub(crate) fn chunk_body(
        uncompressed_size: u64,
        crc: u32,
        compression: &str,
        records: &[u8],
        padding: usize,
    ) -> Vec<u8> {
        let mut b = Vec::new();
        b.extend_from_slice(&1u64.to_le_bytes());
        b.extend_from_slice(&2u64.to_le_bytes());
        b.extend_from_slice(&uncompressed_size.to_le_bytes());
        b.extend_from_slice(&crc.to_le_bytes());
        b.extend_from_slice(&(compression.len() as u32).to_le_bytes());
        b.extend_from_slice(compression.as_bytes());
        b.extend_from_slice(&(records.len() as u64).to_le_bytes());
        b.extend_from_slice(records);
        b.extend(std::iter::repeat_n(0xAB, padding));
        b
    }

    /// One record: opcode, u64 length, body.
    fn record(opcode: u8, body: &[u8]) -> Vec<u8> {
        let mut r = vec![opcode];
        r.extend_from_slice(&(body.len() as u64).to_le_bytes());
        r.extend_from_slice(body);
        r
    }

    /// A message record body: channel 1, sequence, log and publish time, payload.
    fn message(sequence: u32, payload: &[u8]) -> Vec<u8> {
        let mut b = Vec::new();
        b.extend_from_slice(&1u16.to_le_bytes());
        b.extend_from_slice(&sequence.to_le_bytes());
        b.extend_from_slice(&5u64.to_le_bytes());
        b.extend_from_slice(&5u64.to_le_bytes());
        b.extend_from_slice(payload);
        b
    }

    fn open(body: &[u8]) -> Result<Vec<(usize, u8, usize)>, ChunkError> {
        let mut scratch = Vec::new();
        let mut seen = Vec::new();
        open_chunk(100, body, 1 << 20, &mut scratch, |r| {
            seen.push((r.at, r.opcode, r.body.len()));
            Ok(())
        })?;
        Ok(seen)
    }

    #[test]
    fn a_sound_chunk_yields_its_records_in_order() {
        let mut records = record(0x05, &message(0, b"abc"));
        records.extend(record(0x05, &message(1, b"")));
        let crc = crc32fast::hash(&records);
        for compression in ["", "zstd", "lz4"] {
            let stored = compress(compression, &records);
            let body = chunk_body(records.len() as u64, crc, compression, &stored, 3);
            let seen = open(&body).unwrap_or_else(|e| panic!("{compression:?}: {e}"));
            assert_eq!(seen, vec![(0, 0x05, 25), (34, 0x05, 22)], "{compression:?}");
        }
    }

    fn compress(compression: &str, records: &[u8]) -> Vec<u8> {
        match compression {
            "" => records.to_vec(),
            "zstd" => zstd::bulk::compress(records, 3).unwrap(),
            "lz4" => {
                let mut enc = lz4::EncoderBuilder::new().build(Vec::new()).unwrap();
                std::io::Write::write_all(&mut enc, records).unwrap();
                let (out, res) = enc.finish();
                res.unwrap();
                out
            }
            _ => unreachable!(),
        }
    }

    /// A crash the fuzzer found: an inner record longer than what is left of its
    /// chunk. Also a record whose 9-byte frame is cut off, and one whose string field
    /// overruns the record.
    #[test]
    fn an_inner_record_that_overruns_its_chunk_is_refused() {
        let good = record(0x05, &message(0, b"abc"));
        let mut overrun = good.clone();
        overrun[1..9].copy_from_slice(&(u64::MAX - 3).to_le_bytes());
        let mut cut = good.clone();
        cut.extend_from_slice(&[0x05, 1, 0]);
        let mut channel = Vec::new();
        channel.extend_from_slice(&1u16.to_le_bytes());
        channel.extend_from_slice(&1u16.to_le_bytes());
        channel.extend_from_slice(&0x7FFF_FFFFu32.to_le_bytes());
        let field = record(0x04, &channel);
        for (records, expect) in [
            (
                overrun,
                "record 1 (opcode 0x05) at byte 0 of the records claims",
            ),
            (cut, "record 2 at byte 34 of the records: 3 bytes left"),
            (field, "has a field claiming 2147483647 bytes"),
        ] {
            for compression in ["", "zstd", "lz4"] {
                let body = chunk_body(
                    records.len() as u64,
                    0,
                    compression,
                    &compress(compression, &records),
                    0,
                );
                let err = open(&body).expect_err(expect);
                assert_eq!(err.offset, 100);
                let text = err.to_string();
                assert!(text.starts_with("chunk record at byte 100: "), "{text}");
                assert!(text.contains(expect), "{compression:?}: {text}");
            }
        }
    }

    #[test]
    fn a_declared_uncompressed_size_that_lies_is_refused() {
        let records = record(0x05, &message(0, &[7; 200]));
        let n = records.len() as u64;
        for compression in ["", "zstd", "lz4"] {
            let stored = compress(compression, &records);
            for declared in [n - 1, n + 1, 0, 1 << 40] {
                let expect = if declared > 1 << 20 {
                    "more than the 1048576 this file may hold".to_string()
                } else {
                    format!("declares {declared} ")
                };
                let body = chunk_body(declared, 0, compression, &stored, 0);
                let err = open(&body).expect_err(&expect).to_string();
                assert!(err.contains(&expect), "{compression:?} {declared}: {err}");
            }
        }
        // Too small a size stops the decoder one byte past it, not at the real size.
        let big = record(0x05, &message(0, &[0; 500_000]));
        let body = chunk_body(10, 0, "zstd", &compress("zstd", &big), 0);
        let err = open(&body).unwrap_err().to_string();
        assert!(err.ends_with("declares 10 decompressed bytes and decompresses to more than that"));
    }

    #[test]
    fn compressed_garbage_and_bad_headers_are_refused() {
        let records = record(0x05, &message(0, b"abc"));
        let n = records.len() as u64;
        let mut flipped = compress("zstd", &records);
        let last = flipped.len() - 5;
        flipped[last] ^= 0xFF;
        let mut lz4_cut = compress("lz4", &records);
        lz4_cut.truncate(lz4_cut.len() - 6);
        // zstd that decodes to other bytes than were stored: only the CRC can tell.
        let other = compress("zstd", &record(0x05, &message(9, b"abd")));
        let cases: Vec<(Vec<u8>, &str)> = vec![
            (
                chunk_body(n, 0, "zstd", b"not zstd at all", 0),
                "zstd data does not decode",
            ),
            (
                chunk_body(n, 0, "lz4", b"not lz4 at all", 0),
                "lz4 data does not decode",
            ),
            (
                chunk_body(n, crc32fast::hash(&records), "zstd", &flipped, 0),
                "chunk record at byte 100: ",
            ),
            (chunk_body(n, 0, "lz4", &lz4_cut, 0), "lz4"),
            (
                chunk_body(n, crc32fast::hash(&records), "zstd", &other, 0),
                "CRC of the decompressed records",
            ),
            (
                chunk_body(n, 0, "brotli", &records, 0),
                "compression \"brotli\" is not supported",
            ),
            (vec![0; 20], "20 bytes, too short for a chunk header"),
        ];
        for (body, expect) in cases {
            let err = open(&body).expect_err(expect).to_string();
            assert!(err.contains(expect), "{expect}: {err}");
        }
        // A records field longer than the record, and a compression name longer than it.
        let mut body = chunk_body(n, 0, "", &records, 0);
        let at = FIXED_HEADER_LEN + 4;
        body[at..at + 8].copy_from_slice(&(n + 1).to_le_bytes());
        let err = open(&body).unwrap_err().to_string();
        assert!(
            err.contains("the records field claims 35 bytes, 34 remain"),
            "{err}"
        );
        body[FIXED_HEADER_LEN..FIXED_HEADER_LEN + 4].copy_from_slice(&u32::MAX.to_le_bytes());
        let err = open(&body).unwrap_err().to_string();
        assert!(
            err.contains("the compression name claims 4294967295 bytes"),
            "{err}"
        );
    }

    #[test]
    fn records_that_cannot_be_inside_a_chunk_are_refused() {
        let records = record(CHUNK_OPCODE, &chunk_body(0, 0, "", &[], 0));
        let body = chunk_body(records.len() as u64, 0, "", &records, 0);
        let err = open(&body).unwrap_err().to_string();
        assert!(
            err.contains("opcode 0x06, which cannot appear inside a chunk"),
            "{err}"
        );
    }
}
