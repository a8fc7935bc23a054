//! The generic HEKA tree sub-file (`.pul`, `.pgf`, `.amp`, …), HEKA `FileFormat.txt`:
//! magic `"Tree"`, level count, one record size per level, then the records depth-first in
//! pre-order, each followed by its `i32` child count.
//!
//! The byte order is decided once, from the magic read as raw bytes (`"eerT"` ⇒ written
//! little-endian, `"Tree"` ⇒ big-endian). Record sizes always come from the file. Every
//! child count is checked against the bytes that remain before anything is allocated, so a
//! corrupt count is an error naming the tree path, not a huge allocation.

use super::Error;
use super::bytes::{ByteOrder, Record};

/// The magic as a little-endian writer stores it.
const MAGIC_LITTLE: &[u8; 4] = b"eerT";
/// The magic as a big-endian writer stores it.
const MAGIC_BIG: &[u8; 4] = b"Tree";
/// Most levels any known tree has is 5 (`.pul`); allow some room, refuse nonsense.
const MAX_LEVELS: i32 = 16;
/// Largest record size we accept for one level (the biggest known is 1728 bytes).
const MAX_RECORD_BYTES: i32 = 1 << 20;

/// One record of a tree and its children.
#[derive(Debug, Clone)]
pub struct Node<'a> {
    /// The record's bytes, exactly as many as the file's level size says.
    pub record: Record<'a>,
    /// Absolute byte offset of the record in the bundle file.
    pub offset: usize,
    /// Child records in file order.
    pub children: Vec<Node<'a>>,
}

/// A parsed tree sub-file.
#[derive(Debug, Clone)]
pub struct Tree<'a> {
    /// Which sub-file (`.pul`, `.pgf`, `.amp`).
    pub name: &'static str,
    /// Byte order of every record in the tree.
    pub order: ByteOrder,
    /// Record size of each level, bytes, as stored in the file.
    pub level_sizes: Vec<usize>,
    /// The root record.
    pub root: Node<'a>,
}

/// Reads a tree from `bytes` (the sub-file), which starts at absolute offset `base` of the
/// bundle. `level_names` names the levels for error messages (`["root", "group", …]`).
pub fn parse_tree<'a>(
    name: &'static str,
    level_names: &[&'static str],
    bytes: &'a [u8],
    base: usize,
) -> Result<Tree<'a>, Error> {
    let magic: [u8; 4] = match bytes.get(0..4) {
        Some(m) => [m[0], m[1], m[2], m[3]],
        None => {
            return Err(Error::Truncated {
                at: format!("{name} header"),
                offset: base,
                needed: 4,
                remaining: bytes.len(),
            });
        }
    };
    let order = if &magic == MAGIC_LITTLE {
        ByteOrder::Little
    } else if &magic == MAGIC_BIG {
        ByteOrder::Big
    } else {
        return Err(Error::BadTreeMagic {
            tree: name,
            offset: base,
            found: magic,
        });
    };
    let mut cursor = Cursor {
        bytes,
        pos: 4,
        base,
        order,
    };
    let levels = cursor.i32(&format!("{name} header"))?;
    if !(1..=MAX_LEVELS).contains(&levels) {
        return Err(Error::BadField {
            at: format!("{name} header"),
            field: "number of levels",
            found: levels.to_string(),
            expected: format!("1 to {MAX_LEVELS}"),
        });
    }
    let mut level_sizes = Vec::with_capacity(levels as usize);
    for level in 0..levels {
        let size = cursor.i32(&format!("{name} header"))?;
        if !(0..=MAX_RECORD_BYTES).contains(&size) {
            return Err(Error::BadField {
                at: format!("{name} header"),
                field: "level size",
                found: format!("{size} (level {level})"),
                expected: format!("0 to {MAX_RECORD_BYTES} bytes"),
            });
        }
        level_sizes.push(size as usize);
    }
    let mut path = Vec::new();
    let root = read_node(&mut cursor, &level_sizes, 0, name, level_names, &mut path)?;
    Ok(Tree {
        name,
        order,
        level_sizes,
        root,
    })
}

/// Where the reader stands in the tree bytes.
struct Cursor<'a> {
    bytes: &'a [u8],
    pos: usize,
    base: usize,
    order: ByteOrder,
}

impl<'a> Cursor<'a> {
    fn remaining(&self) -> usize {
        self.bytes.len() - self.pos
    }

    fn take(&mut self, n: usize, at: &str) -> Result<&'a [u8], Error> {
        if self.remaining() < n {
            return Err(Error::Truncated {
                at: at.to_string(),
                offset: self.base + self.pos,
                needed: n,
                remaining: self.remaining(),
            });
        }
        let out = &self.bytes[self.pos..self.pos + n];
        self.pos += n;
        Ok(out)
    }

    fn i32(&mut self, at: &str) -> Result<i32, Error> {
        let raw = self.take(4, at)?;
        Ok(self.order.i32([raw[0], raw[1], raw[2], raw[3]]))
    }
}

/// A tree path for messages: `.pul group 1, series 2, sweep 4` (1-based, root omitted).
fn describe(name: &str, level_names: &[&str], path: &[usize]) -> String {
    if path.is_empty() {
        return format!("{name} root");
    }
    let parts: Vec<String> = path
        .iter()
        .enumerate()
        .map(|(depth, idx)| {
            let level = level_names.get(depth + 1).copied().unwrap_or("record");
            format!("{level} {}", idx + 1)
        })
        .collect();
    format!("{name} {}", parts.join(", "))
}

fn read_node<'a>(
    cursor: &mut Cursor<'a>,
    sizes: &[usize],
    level: usize,
    name: &str,
    level_names: &[&str],
    path: &mut Vec<usize>,
) -> Result<Node<'a>, Error> {
    let at = describe(name, level_names, path);
    let offset = cursor.base + cursor.pos;
    let bytes = cursor.take(sizes[level], &at)?;
    let count = cursor.i32(&at)?;
    if count < 0 {
        return Err(Error::BadField {
            at,
            field: "number of children",
            found: count.to_string(),
            expected: "0 or more".into(),
        });
    }
    let count = count as usize;
    if count > 0 && level + 1 >= sizes.len() {
        return Err(Error::BadField {
            at,
            field: "number of children",
            found: count.to_string(),
            expected: format!("0 (level {level} is the last of {})", sizes.len()),
        });
    }
    if count > 0 {
        // Each child takes at least its record and its own child count.
        let per_child = sizes[level + 1] + 4;
        let needed = count.saturating_mul(per_child);
        if needed > cursor.remaining() {
            return Err(Error::TooManyChildren {
                at,
                count,
                needed,
                remaining: cursor.remaining(),
            });
        }
    }
    let mut children = Vec::with_capacity(count);
    for i in 0..count {
        path.push(i);
        let child = read_node(cursor, sizes, level + 1, name, level_names, path);
        path.pop();
        children.push(child?);
    }
    Ok(Node {
        record: Record::new(bytes, cursor.order),
        offset,
        children,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A little tree: root (8 bytes) with two children (4 bytes), little-endian.
    fn little_tree(children: i32) -> Vec<u8> {
        let mut b = Vec::new();
        b.extend_from_slice(b"eerT");
        b.extend_from_slice(&2i32.to_le_bytes());
        b.extend_from_slice(&8i32.to_le_bytes());
        b.extend_from_slice(&4i32.to_le_bytes());
        b.extend_from_slice(&[1u8; 8]);
        b.extend_from_slice(&children.to_le_bytes());
        for k in 0..2u8 {
            b.extend_from_slice(&[k; 4]);
            b.extend_from_slice(&0i32.to_le_bytes());
        }
        b
    }

    #[test]
    fn parses_shape_and_sizes() {
        let bytes = little_tree(2);
        let tree = parse_tree(".x", &["root", "child"], &bytes, 100).expect("parses");
        assert_eq!(tree.order, ByteOrder::Little);
        assert_eq!(tree.level_sizes, vec![8, 4]);
        assert_eq!(tree.root.children.len(), 2);
        assert_eq!(tree.root.offset, 116);
        assert_eq!(tree.root.children[1].record.u8(0), 1);
        assert_eq!(tree.root.children[1].offset, 100 + 16 + 12 + 8);
    }

    #[test]
    fn huge_child_count_is_an_error_not_an_allocation() {
        let bytes = little_tree(i32::MAX);
        let err = parse_tree(".x", &["root", "child"], &bytes, 0).unwrap_err();
        let text = err.to_string();
        assert!(text.contains(".x root"), "{text}");
        assert!(text.contains("2147483647"), "{text}");
    }

    #[test]
    fn bad_magic_and_truncation() {
        let mut bytes = little_tree(2);
        bytes[0] = b'x';
        assert!(matches!(
            parse_tree(".x", &["root"], &bytes, 0),
            Err(Error::BadTreeMagic { .. })
        ));
        let bytes = little_tree(2);
        let err = parse_tree(".x", &["root", "child"], &bytes[..bytes.len() - 3], 0).unwrap_err();
        assert!(
            err.to_string().contains(".x root: claims 2 children"),
            "{err}"
        );
    }
}
