//! `mcap` 0.26.0: an uncompressed chunk whose inner record runs past the chunk's end.
//!
//! `sans_io::LinearReader` reads an inner record of an uncompressed chunk by its own
//! length (`consume!(OPCODE_LEN_SIZE + len)`), which here reaches past the chunk into the
//! bytes after it, then does `state.compressed_remaining -= (OPCODE_LEN_SIZE + len)`
//! (`src/sans_io/linear_reader.rs`, line 745) with `compressed_remaining` smaller than
//! that: with overflow checks on (debug builds, fuzz builds) the reader panics with
//! "attempt to subtract with overflow"; in release it wraps, and the reader goes on
//! reading the file's following bytes as if they were inside the chunk.
//!
//! Expected: an error (the record is longer than what is left of the chunk).
//! Run: `cargo run` in this directory (debug: panics), `cargo run --release` (wraps).

use mcap::sans_io::{LinearReadEvent, LinearReader};

const MAGIC: &[u8] = b"\x89MCAP0\r\n";

fn record(opcode: u8, body: &[u8]) -> Vec<u8> {
    let mut r = vec![opcode];
    r.extend_from_slice(&(body.len() as u64).to_le_bytes());
    r.extend_from_slice(body);
    r
}

fn string(s: &str) -> Vec<u8> {
    let mut b = (s.len() as u32).to_le_bytes().to_vec();
    b.extend_from_slice(s.as_bytes());
    b
}

/// Magic, a Header, a Chunk (no compression, no CRC) whose 9 record bytes declare one
/// inner record of opcode 0x01 and length 10 (19 bytes: 10 past the chunk's end), then
/// 32 bytes of padding so the reader can consume them, and the end magic.
fn file() -> Vec<u8> {
    let mut f = MAGIC.to_vec();
    let mut header = string("");
    header.extend(string(""));
    f.extend(record(0x01, &header));
    let inner = {
        let mut r = vec![0x01];
        r.extend_from_slice(&10u64.to_le_bytes());
        r
    };
    let mut chunk = Vec::new();
    chunk.extend_from_slice(&0u64.to_le_bytes()); // message_start_time
    chunk.extend_from_slice(&0u64.to_le_bytes()); // message_end_time
    chunk.extend_from_slice(&(inner.len() as u64).to_le_bytes()); // uncompressed_size
    chunk.extend_from_slice(&0u32.to_le_bytes()); // uncompressed_crc (none)
    chunk.extend(string("")); // compression: none
    chunk.extend_from_slice(&(inner.len() as u64).to_le_bytes()); // records length
    chunk.extend_from_slice(&inner);
    f.extend(record(0x06, &chunk));
    f.extend_from_slice(&[0u8; 32]);
    f.extend_from_slice(MAGIC);
    f
}

fn main() {
    let data = file();
    let mut reader = LinearReader::new();
    let mut fed = 0;
    loop {
        match reader.next_event() {
            None => {
                println!("end of file");
                break;
            }
            Some(Err(e)) => {
                println!("error (the expected outcome): {e}");
                break;
            }
            Some(Ok(LinearReadEvent::ReadRequest(n))) => {
                let n = n.min(data.len() - fed);
                reader.insert(n).copy_from_slice(&data[fed..fed + n]);
                reader.notify_read(n);
                fed += n;
            }
            Some(Ok(LinearReadEvent::Record { opcode, data })) => {
                println!("record opcode {opcode:#04x}, {} bytes", data.len());
            }
        }
    }
}
