//! On-disk cache of deformation libraries.
//!
//! Format (little-endian, version 1): magic `WTLIB\0\0\x01` (8 bytes); u32 lengths of the
//! key, w, φ and y grids; the key (UTF-8); then f64 arrays: inner radius, w, φ, y, force
//! (n_w), gradient (n_w·n_φ·n_y·9). Every length is checked against the bytes present
//! before anything is allocated; a file that does not match is treated as absent (and
//! rebuilt). Writing goes through a temporary file and a rename, so a reader never sees a
//! half-written library; [`super::load_or_build`] takes a lock file so that processes
//! sharing the cache build each library once.

use std::path::{Path, PathBuf};

use super::library::DeformationLibrary;

const MAGIC: &[u8; 8] = b"WTLIB\0\0\x01";

/// Why a cache file was not used.
#[derive(Debug, thiserror::Error)]
pub enum CacheError {
    /// Reading or writing failed.
    #[error("{path}: {source}")]
    Io {
        /// The cache file.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The bytes are not a library of this version.
    #[error("{path}: byte {offset}: {message}")]
    Format {
        /// The cache file.
        path: String,
        /// Where the problem was found.
        offset: usize,
        /// What was wrong.
        message: String,
    },
}

/// The cache directory: `explicit`, else the user's cache directory + `wormtouch`, else
/// `./.wormtouch-cache`. The library reads no environment variable: the command line's
/// `--cache` takes `$WORMTOUCH_CACHE` as its default (`cli::CacheArgs`).
pub fn cache_dir(explicit: Option<&Path>) -> PathBuf {
    if let Some(p) = explicit {
        return p.to_path_buf();
    }
    dirs::cache_dir()
        .map(|d| d.join("wormtouch"))
        .unwrap_or_else(|| PathBuf::from(".wormtouch-cache"))
}

/// File of a key in a cache directory.
pub fn cache_file(dir: &Path, key: &str) -> PathBuf {
    dir.join(format!("{key}.wtlib"))
}

/// Serializes a library.
pub fn encode(lib: &DeformationLibrary) -> Vec<u8> {
    let mut b = Vec::with_capacity(64 + 8 * (lib.gradient.len() * 9 + lib.w_um.len() * 2));
    b.extend_from_slice(MAGIC);
    for n in [
        lib.scene_key.len(),
        lib.w_um.len(),
        lib.phi_rad.len(),
        lib.y_um.len(),
    ] {
        b.extend_from_slice(&(n as u32).to_le_bytes());
    }
    b.extend_from_slice(lib.scene_key.as_bytes());
    b.extend_from_slice(&lib.inner_radius_um.to_le_bytes());
    for v in lib
        .w_um
        .iter()
        .chain(&lib.phi_rad)
        .chain(&lib.y_um)
        .chain(&lib.force_un)
    {
        b.extend_from_slice(&v.to_le_bytes());
    }
    for g in &lib.gradient {
        for v in g {
            b.extend_from_slice(&v.to_le_bytes());
        }
    }
    b
}

/// Parses a library; `path` names it in errors.
pub fn decode(bytes: &[u8], path: &str) -> Result<DeformationLibrary, CacheError> {
    let err = |offset: usize, message: String| CacheError::Format {
        path: path.to_string(),
        offset,
        message,
    };
    if bytes.len() < 24 || &bytes[..8] != MAGIC {
        return Err(err(
            0,
            "not a wormtouch library (magic or version differs)".into(),
        ));
    }
    let u32_at = |o: usize| {
        u32::from_le_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]) as usize
    };
    let (nk, nw, np, ny) = (u32_at(8), u32_at(12), u32_at(16), u32_at(20));
    let n_grad = nw
        .checked_mul(np)
        .and_then(|v| v.checked_mul(ny))
        .and_then(|v| v.checked_mul(9))
        .ok_or_else(|| err(12, "grid sizes overflow".into()))?;
    let n_f64 = 1 + nw + np + ny + nw + n_grad;
    let need = 24usize
        .checked_add(nk)
        .and_then(|v| v.checked_add(n_f64.checked_mul(8)?))
        .ok_or_else(|| err(12, "sizes overflow".into()))?;
    if bytes.len() != need {
        return Err(err(
            24,
            format!(
                "header claims {need} bytes ({nw}×{np}×{ny} grid), file has {}",
                bytes.len()
            ),
        ));
    }
    let key = std::str::from_utf8(&bytes[24..24 + nk])
        .map_err(|_| err(24, "key is not UTF-8".into()))?
        .to_string();
    let mut o = 24 + nk;
    let mut take = |n: usize| -> Vec<f64> {
        let v = bytes[o..o + 8 * n]
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
            .collect();
        o += 8 * n;
        v
    };
    let inner = take(1)[0];
    let w_um = take(nw);
    let phi_rad = take(np);
    let y_um = take(ny);
    let force_un = take(nw);
    let flat = take(n_grad);
    let gradient = flat
        .chunks_exact(9)
        .map(|c| {
            let mut g = [0.0; 9];
            g.copy_from_slice(c);
            g
        })
        .collect();
    let lib = DeformationLibrary {
        scene_key: key,
        w_um,
        phi_rad,
        y_um,
        gradient,
        force_un,
        inner_radius_um: inner,
    };
    lib.validate().map_err(|e| err(24 + nk, e.to_string()))?;
    Ok(lib)
}

/// Reads a library from a file.
pub fn read(path: &Path) -> Result<DeformationLibrary, CacheError> {
    let shown = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| CacheError::Io {
        path: shown.clone(),
        source,
    })?;
    decode(&bytes, &shown)
}

/// Writes a library atomically ([`crate::atomic::write_atomic`]: a temporary file unique
/// to the process and call, then a rename), so concurrent writers never interleave.
pub fn write(path: &Path, lib: &DeformationLibrary) -> Result<(), CacheError> {
    let shown = path.display().to_string();
    let io = |source| CacheError::Io {
        path: shown.clone(),
        source,
    };
    crate::atomic::write_atomic(path, &encode(lib)).map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lib() -> DeformationLibrary {
        let (nw, np, ny) = (3, 2, 4);
        DeformationLibrary {
            scene_key: "abc".into(),
            w_um: vec![0.0, 1.0, 2.0],
            phi_rad: vec![0.0, 0.1],
            y_um: vec![0.0, 1.0, 2.0, 3.0],
            gradient: (0..nw * np * ny)
                .map(|k| {
                    [
                        1.0 + k as f64 * 1e-3,
                        0.0,
                        0.0,
                        0.0,
                        1.0,
                        0.0,
                        0.0,
                        0.0,
                        1.0,
                    ]
                })
                .collect(),
            force_un: vec![0.0, 1.5, 3.5],
            inner_radius_um: 24.0,
        }
    }

    #[test]
    fn round_trips_bit_for_bit() {
        let l = lib();
        assert_eq!(decode(&encode(&l), "x").unwrap(), l);
    }

    #[test]
    fn truncated_and_foreign_files_are_refused() {
        let b = encode(&lib());
        for cut in [0, 7, 23, 30, b.len() - 1] {
            assert!(decode(&b[..cut], "x").is_err(), "cut at {cut}");
        }
        let mut huge = b.clone();
        huge[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
        let e = decode(&huge, "lib.wtlib").unwrap_err().to_string();
        assert!(e.contains("lib.wtlib") && e.contains("claims"), "{e}");
        let mut bad = b;
        bad[0] = b'X';
        assert!(decode(&bad, "x").is_err());
    }
}
