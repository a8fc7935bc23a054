//! The bundle header (`DataFile_v9.txt`): 256 bytes at the start of a `DAT2` `.dat` file
//! naming where each sub-file (`.pul`, `.pgf`, `.amp`, …) lies inside it.
//!
//! Byte order of the header: the `oIsLittleEndian` flag at byte 52. Items are found by
//! extension, never by slot (slots are not sorted by offset and some are empty).

use super::Error;
use super::bytes::{ByteOrder, Record};

/// Header size, bytes.
pub const HEADER_BYTES: usize = 256;
/// `oSignature` char8.
pub const SIGNATURE: usize = 0;
/// `oVersion` char32.
pub const VERSION: usize = 8;
/// `oTime` f64.
pub const TIME: usize = 40;
/// `oItems` i32.
pub const ITEMS: usize = 48;
/// `oIsLittleEndian` u8.
pub const IS_LITTLE_ENDIAN: usize = 52;
/// `oBundleItems`: 12 × 16 bytes.
pub const BUNDLE_ITEMS: usize = 64;
/// Size of one BundleItem.
pub const ITEM_BYTES: usize = 16;
/// Number of item slots.
pub const ITEM_SLOTS: usize = 12;
/// BundleItem `oStart` i32.
pub const ITEM_START: usize = 0;
/// BundleItem `oLength` i32.
pub const ITEM_LENGTH: usize = 4;
/// BundleItem `oExtension` char8.
pub const ITEM_EXTENSION: usize = 8;

/// One bundled sub-file.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct BundleItem {
    /// Extension, e.g. `.pul`.
    pub extension: String,
    /// Absolute offset in the bundle.
    pub start: usize,
    /// Length, bytes.
    pub length: usize,
}

/// The parsed bundle header.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BundleHeader {
    /// `oVersion`, e.g. `v2x90.5, 09-Apr-2019`.
    pub version: String,
    /// Byte order of the header fields.
    pub order: ByteOrder,
    /// `oTime`, HEKA seconds.
    pub time: f64,
    /// The non-empty items.
    pub items: Vec<BundleItem>,
}

impl BundleHeader {
    /// Parses the header of `file` (the whole bundle) and checks every item lies inside it.
    pub fn parse(file: &[u8]) -> Result<BundleHeader, Error> {
        if file.is_empty() {
            return Err(Error::Empty);
        }
        let sig_len = file.len().min(4);
        let signature = &file[..sig_len];
        if signature != b"DAT2" {
            let found = String::from_utf8_lossy(signature).into_owned();
            return Err(Error::Signature { found });
        }
        if file.len() < HEADER_BYTES {
            return Err(Error::Truncated {
                at: "bundle header".into(),
                offset: 0,
                needed: HEADER_BYTES,
                remaining: file.len(),
            });
        }
        let order = if file[IS_LITTLE_ENDIAN] != 0 {
            ByteOrder::Little
        } else {
            ByteOrder::Big
        };
        let r = Record::new(&file[..HEADER_BYTES], order);
        let mut items = Vec::new();
        for slot in 0..ITEM_SLOTS {
            let base = BUNDLE_ITEMS + slot * ITEM_BYTES;
            let start = r.i32(base + ITEM_START);
            let length = r.i32(base + ITEM_LENGTH);
            let extension = r.string(base + ITEM_EXTENSION, 8);
            if extension.is_empty() && length == 0 {
                continue;
            }
            let at = format!("bundle item {} ({extension})", slot + 1);
            let (Ok(start), Ok(length)) = (usize::try_from(start), usize::try_from(length)) else {
                return Err(Error::BadField {
                    at,
                    field: "start/length",
                    found: format!("{start} / {length}"),
                    expected: "non-negative byte counts".into(),
                });
            };
            if start.checked_add(length).is_none_or(|end| end > file.len()) {
                return Err(Error::ItemOutOfFile {
                    extension,
                    start,
                    length,
                    file_len: file.len(),
                });
            }
            items.push(BundleItem {
                extension,
                start,
                length,
            });
        }
        Ok(BundleHeader {
            version: r.string(VERSION, 32),
            order,
            time: r.f64(TIME),
            items,
        })
    }

    /// The item with this extension (e.g. `.pul`), if bundled and non-empty.
    pub fn item(&self, extension: &str) -> Option<&BundleItem> {
        self.items
            .iter()
            .find(|i| i.extension.eq_ignore_ascii_case(extension) && i.length > 0)
    }
}
