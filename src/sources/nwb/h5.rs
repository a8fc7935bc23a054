//! The HDF5 layer under the NWB writer and reader: typed helpers over `hdf5-metno` (the
//! system libhdf5) for what NWB files are made of — groups, scalar and string attributes,
//! scalar and 1-D datasets, chunked compressed sample datasets, object references, compound
//! `(idx_start, count, timeseries)` references and soft links — with every failure turned
//! into an [`H5Error`] that names the file and the object.
//!
//! Nothing here knows NWB: `writer` and `reader` (and any later reader of the field's NWB
//! files) build on these calls. Reads are bounded: a dataset larger than the caller's
//! element limit is refused before anything is allocated.

use std::path::Path;

use hdf5::types::{TypeDescriptor, VarLenAscii, VarLenUnicode};
use hdf5::{Dataset, File, Group, Location, ObjectReference, ObjectReference1, ReferencedObject};
use hdf5_metno as hdf5;

/// Why an HDF5 operation failed: the file, the object (an HDF5 path) and what went wrong.
#[derive(Debug, thiserror::Error)]
#[error("{file}: {object}: {what}")]
pub struct H5Error {
    /// The file, as given.
    pub file: String,
    /// The HDF5 path of the object concerned (`/acquisition/x/data`).
    pub object: String,
    /// What went wrong, with the library's message where it gave one.
    pub what: String,
}

/// Results of this layer.
pub type H5Result<T> = Result<T, H5Error>;

/// One `(idx_start, count, timeseries)` element of an NWB `TimeSeriesReferenceVectorData`
/// column: a slice of a TimeSeries, by object reference.
#[derive(hdf5::H5Type, Clone, Copy, Debug)]
#[repr(C)]
pub struct TimeSeriesRef {
    /// First sample of the slice (−1: none).
    pub idx_start: i32,
    /// Samples in the slice (−1: none).
    pub count: i32,
    /// The TimeSeries group.
    pub timeseries: ObjectReference1,
}

/// An open HDF5 file and its name, so every error can say which file it concerns.
pub struct H5File {
    file: File,
    name: String,
}

/// Shuffle + deflate level of sample datasets: lossless, and quantized samples (16-bit
/// ADC values in SI units) shrink several-fold.
pub const DEFLATE_LEVEL: u8 = 4;

/// Samples per chunk of a sample dataset (at most; a shorter dataset is one chunk).
pub const SAMPLE_CHUNK: usize = 16_384;

impl H5File {
    /// Creates (truncating) the file at `path`.
    pub fn create(path: &Path) -> H5Result<H5File> {
        Self::create_named(path, &path.display().to_string())
    }

    /// Creates (truncating) the file at `path`, named `name` in errors (a temporary file
    /// named after the file it becomes).
    pub fn create_named(path: &Path, name: &str) -> H5Result<H5File> {
        let name = name.to_string();
        let file = File::create(path).map_err(|e| H5Error {
            file: name.clone(),
            object: "/".into(),
            what: format!("cannot create the HDF5 file: {e}"),
        })?;
        Ok(H5File { file, name })
    }

    /// Opens the file at `path` read-only.
    pub fn open(path: &Path) -> H5Result<H5File> {
        let name = path.display().to_string();
        let file = File::open(path).map_err(|e| H5Error {
            file: name.clone(),
            object: "/".into(),
            what: format!("cannot open as HDF5: {e}"),
        })?;
        Ok(H5File { file, name })
    }

    /// The file name, as given.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// An error about `object` in this file.
    pub fn err(&self, object: &str, what: impl std::fmt::Display) -> H5Error {
        H5Error {
            file: self.name.clone(),
            object: object.to_string(),
            what: what.to_string(),
        }
    }

    /// The root group.
    pub fn root(&self) -> H5Result<Group> {
        self.group("/")
    }

    /// The group at `path`.
    pub fn group(&self, path: &str) -> H5Result<Group> {
        self.file
            .group(path)
            .map_err(|e| self.err(path, format!("no such group ({e})")))
    }

    /// Whether `path` names a link (group, dataset or soft link) in the file. Every parent
    /// is checked first, so a missing parent answers false rather than failing.
    pub fn exists(&self, path: &str) -> bool {
        let mut at = String::new();
        for part in path.split('/').filter(|p| !p.is_empty()) {
            let parent = if at.is_empty() {
                "/".to_string()
            } else {
                at.clone()
            };
            at = format!("{at}/{part}");
            match self.file.group(&parent) {
                Ok(g) if g.link_exists(part) => {}
                _ => return false,
            }
        }
        true
    }

    /// The dataset at `path`.
    pub fn dataset(&self, path: &str) -> H5Result<Dataset> {
        self.file
            .dataset(path)
            .map_err(|e| self.err(path, format!("no such dataset ({e})")))
    }

    /// Creates the group at `path` (its parent must exist).
    pub fn create_group(&self, path: &str) -> H5Result<Group> {
        let (parent, name) = split_path(path);
        self.group(parent)?
            .create_group(name)
            .map_err(|e| self.err(path, format!("cannot create group: {e}")))
    }

    /// Flushes and closes the file.
    pub fn close(self) -> H5Result<()> {
        let name = self.name.clone();
        self.file.close().map_err(|e| H5Error {
            file: name,
            object: "/".into(),
            what: format!("cannot close: {e}"),
        })
    }

    // --- writing -------------------------------------------------------------------------

    /// Writes a scalar UTF-8 string attribute on `loc`.
    pub fn attr_str(&self, loc: &Location, name: &str, value: &str) -> H5Result<()> {
        let v = unicode(value).map_err(|e| self.err(&at(loc, name), e))?;
        loc.new_attr::<VarLenUnicode>()
            .shape(())
            .create(name)
            .and_then(|a| a.write_scalar(&v))
            .map_err(|e| self.err(&at(loc, name), format!("cannot write attribute: {e}")))
    }

    /// Writes a 1-D UTF-8 string array attribute on `loc`.
    pub fn attr_str_array(&self, loc: &Location, name: &str, values: &[&str]) -> H5Result<()> {
        let v: Vec<VarLenUnicode> = values
            .iter()
            .map(|s| unicode(s))
            .collect::<Result<_, _>>()
            .map_err(|e| self.err(&at(loc, name), e))?;
        loc.new_attr::<VarLenUnicode>()
            .shape(v.len())
            .create(name)
            .and_then(|a| a.write_raw(&v))
            .map_err(|e| self.err(&at(loc, name), format!("cannot write attribute: {e}")))
    }

    /// Writes a scalar attribute of a numeric type on `loc`.
    pub fn attr_num<T: hdf5::H5Type>(&self, loc: &Location, name: &str, value: T) -> H5Result<()> {
        loc.new_attr::<T>()
            .shape(())
            .create(name)
            .and_then(|a| a.write_scalar(&value))
            .map_err(|e| self.err(&at(loc, name), format!("cannot write attribute: {e}")))
    }

    /// Writes an attribute holding an object reference to `target` (an absolute path).
    pub fn attr_ref(&self, loc: &Location, name: &str, target: &str) -> H5Result<()> {
        let r = self.reference(target)?;
        loc.new_attr::<ObjectReference1>()
            .shape(())
            .create(name)
            .and_then(|a| a.write_scalar(&r))
            .map_err(|e| self.err(&at(loc, name), format!("cannot write attribute: {e}")))
    }

    /// An object reference to the object at the absolute path `target`.
    pub fn reference(&self, target: &str) -> H5Result<ObjectReference1> {
        let root = self.root()?;
        ObjectReference1::create(&root, target)
            .map_err(|e| self.err(target, format!("cannot reference: {e}")))
    }

    /// Writes a scalar UTF-8 string dataset `name` in `group`.
    pub fn dataset_str(&self, group: &Group, name: &str, value: &str) -> H5Result<Dataset> {
        let v = unicode(value).map_err(|e| self.err(&at(group, name), e))?;
        group
            .new_dataset::<VarLenUnicode>()
            .shape(())
            .create(name)
            .and_then(|d| d.write_scalar(&v).map(|()| d))
            .map_err(|e| self.err(&at(group, name), format!("cannot write dataset: {e}")))
    }

    /// Writes a scalar ASCII string dataset (NWB's `isodatetime`, as pynwb writes it).
    pub fn dataset_ascii(&self, group: &Group, name: &str, value: &str) -> H5Result<Dataset> {
        let v = ascii(value).map_err(|e| self.err(&at(group, name), e))?;
        group
            .new_dataset::<VarLenAscii>()
            .shape(())
            .create(name)
            .and_then(|d| d.write_scalar(&v).map(|()| d))
            .map_err(|e| self.err(&at(group, name), format!("cannot write dataset: {e}")))
    }

    /// Writes a 1-D ASCII string dataset.
    pub fn dataset_ascii_array(
        &self,
        group: &Group,
        name: &str,
        values: &[&str],
    ) -> H5Result<Dataset> {
        let v: Vec<VarLenAscii> = values
            .iter()
            .map(|s| ascii(s))
            .collect::<Result<_, _>>()
            .map_err(|e| self.err(&at(group, name), e))?;
        group
            .new_dataset::<VarLenAscii>()
            .shape(v.len())
            .create(name)
            .and_then(|d| d.write_raw(&v).map(|()| d))
            .map_err(|e| self.err(&at(group, name), format!("cannot write dataset: {e}")))
    }

    /// Writes a 1-D UTF-8 string dataset.
    pub fn dataset_str_array(
        &self,
        group: &Group,
        name: &str,
        values: &[String],
    ) -> H5Result<Dataset> {
        let v: Vec<VarLenUnicode> = values
            .iter()
            .map(|s| unicode(s))
            .collect::<Result<_, _>>()
            .map_err(|e| self.err(&at(group, name), e))?;
        self.dataset_array(group, name, &v)
    }

    /// Writes a scalar numeric dataset.
    pub fn dataset_num<T: hdf5::H5Type>(
        &self,
        group: &Group,
        name: &str,
        value: T,
    ) -> H5Result<Dataset> {
        group
            .new_dataset::<T>()
            .shape(())
            .create(name)
            .and_then(|d| d.write_scalar(&value).map(|()| d))
            .map_err(|e| self.err(&at(group, name), format!("cannot write dataset: {e}")))
    }

    /// Writes a small 1-D dataset (a table column), contiguous; an empty one is written
    /// with a zero-length extent.
    pub fn dataset_array<T: hdf5::H5Type>(
        &self,
        group: &Group,
        name: &str,
        values: &[T],
    ) -> H5Result<Dataset> {
        group
            .new_dataset::<T>()
            .shape(values.len())
            .create(name)
            .and_then(|d| {
                if values.is_empty() {
                    Ok(d)
                } else {
                    d.write_raw(values).map(|()| d)
                }
            })
            .map_err(|e| self.err(&at(group, name), format!("cannot write dataset: {e}")))
    }

    /// Writes a 1-D sample dataset (f64, f32 or integers), chunked ([`SAMPLE_CHUNK`]),
    /// shuffled and deflated ([`DEFLATE_LEVEL`]).
    pub fn dataset_samples<T: hdf5::H5Type>(
        &self,
        group: &Group,
        name: &str,
        values: &[T],
    ) -> H5Result<Dataset> {
        let object = at(group, name);
        if values.is_empty() {
            return self.dataset_array(group, name, values);
        }
        let chunk = values.len().min(SAMPLE_CHUNK);
        group
            .new_dataset::<T>()
            .shape(values.len())
            .chunk(chunk)
            .shuffle()
            .deflate(DEFLATE_LEVEL)
            .create(name)
            .and_then(|d| d.write_raw(values).map(|()| d))
            .map_err(|e| self.err(&object, format!("cannot write samples: {e}")))
    }

    /// Writes a 1-D dataset of object references to the absolute paths `targets`.
    pub fn dataset_refs(&self, group: &Group, name: &str, targets: &[String]) -> H5Result<Dataset> {
        let refs: Vec<ObjectReference1> = targets
            .iter()
            .map(|t| self.reference(t))
            .collect::<Result<_, _>>()?;
        self.dataset_array(group, name, &refs)
    }

    /// Writes a 1-D `TimeSeriesReferenceVectorData` dataset: `(idx_start, count, path)`.
    pub fn dataset_ts_refs(
        &self,
        group: &Group,
        name: &str,
        rows: &[(i32, i32, String)],
    ) -> H5Result<Dataset> {
        let refs: Vec<TimeSeriesRef> = rows
            .iter()
            .map(|(idx_start, count, path)| {
                Ok(TimeSeriesRef {
                    idx_start: *idx_start,
                    count: *count,
                    timeseries: self.reference(path)?,
                })
            })
            .collect::<H5Result<_>>()?;
        self.dataset_array(group, name, &refs)
    }

    /// Creates a soft link `name` in `group` pointing to the absolute path `target`.
    pub fn soft_link(&self, group: &Group, name: &str, target: &str) -> H5Result<()> {
        group
            .link_soft(target, name)
            .map_err(|e| self.err(&at(group, name), format!("cannot link to {target}: {e}")))
    }

    // --- reading -------------------------------------------------------------------------

    /// The names of the members of the group at `path`, sorted.
    pub fn members(&self, path: &str) -> H5Result<Vec<String>> {
        let mut names = self
            .group(path)?
            .member_names()
            .map_err(|e| self.err(path, format!("cannot list members: {e}")))?;
        names.sort();
        Ok(names)
    }

    /// Whether `loc` has the attribute `name`.
    pub fn has_attr(&self, loc: &Location, name: &str) -> bool {
        loc.attr_names().is_ok_and(|n| n.iter().any(|a| a == name))
    }

    /// A scalar string attribute (UTF-8 or ASCII, variable or fixed length).
    pub fn read_attr_str(&self, loc: &Location, name: &str) -> H5Result<String> {
        let object = at(loc, name);
        let attr = loc
            .attr(name)
            .map_err(|e| self.err(&object, format!("missing attribute ({e})")))?;
        let dtype = attr
            .dtype()
            .and_then(|t| t.to_descriptor())
            .map_err(|e| self.err(&object, e))?;
        let text = match dtype {
            TypeDescriptor::VarLenUnicode => {
                attr.read_scalar::<VarLenUnicode>().map(|s| s.to_string())
            }
            TypeDescriptor::VarLenAscii => attr.read_scalar::<VarLenAscii>().map(|s| s.to_string()),
            other => return Err(self.err(&object, format!("is {other}, expected a string"))),
        };
        text.map_err(|e| self.err(&object, format!("cannot read: {e}")))
    }

    /// A scalar numeric attribute, converted to f64.
    pub fn read_attr_f64(&self, loc: &Location, name: &str) -> H5Result<f64> {
        let object = at(loc, name);
        loc.attr(name)
            .and_then(|a| a.read_scalar::<f64>())
            .map_err(|e| self.err(&object, format!("cannot read as a number: {e}")))
    }

    /// A 1-D string array attribute.
    pub fn read_attr_str_array(&self, loc: &Location, name: &str) -> H5Result<Vec<String>> {
        let object = at(loc, name);
        let attr = loc
            .attr(name)
            .map_err(|e| self.err(&object, format!("missing attribute ({e})")))?;
        if attr.size() == 0 {
            return Ok(Vec::new());
        }
        let dtype = attr
            .dtype()
            .and_then(|t| t.to_descriptor())
            .map_err(|e| self.err(&object, e))?;
        let v = match dtype {
            TypeDescriptor::VarLenUnicode => attr
                .read_raw::<VarLenUnicode>()
                .map(|v| v.iter().map(|s| s.to_string()).collect()),
            TypeDescriptor::VarLenAscii => attr
                .read_raw::<VarLenAscii>()
                .map(|v| v.iter().map(|s| s.to_string()).collect()),
            other => return Err(self.err(&object, format!("is {other}, expected strings"))),
        };
        v.map_err(|e| self.err(&object, format!("cannot read: {e}")))
    }

    /// The absolute path of the object an object-reference attribute points to.
    pub fn read_attr_ref(&self, loc: &Location, name: &str) -> H5Result<String> {
        let object = at(loc, name);
        let r = loc
            .attr(name)
            .and_then(|a| a.read_scalar::<ObjectReference1>())
            .map_err(|e| self.err(&object, format!("cannot read as a reference: {e}")))?;
        self.dereference(&r, &object)
    }

    /// A scalar string dataset.
    pub fn read_str(&self, path: &str) -> H5Result<String> {
        let d = self.dataset(path)?;
        let dtype = d
            .dtype()
            .and_then(|t| t.to_descriptor())
            .map_err(|e| self.err(path, e))?;
        let text = match dtype {
            TypeDescriptor::VarLenUnicode => {
                d.read_scalar::<VarLenUnicode>().map(|s| s.to_string())
            }
            TypeDescriptor::VarLenAscii => d.read_scalar::<VarLenAscii>().map(|s| s.to_string()),
            other => return Err(self.err(path, format!("is {other}, expected a string"))),
        };
        text.map_err(|e| self.err(path, format!("cannot read: {e}")))
    }

    /// A scalar numeric dataset, converted to f64.
    pub fn read_f64(&self, path: &str) -> H5Result<f64> {
        self.dataset(path)?
            .read_scalar::<f64>()
            .map_err(|e| self.err(path, format!("cannot read as a number: {e}")))
    }

    /// A 1-D numeric dataset converted to f64, refused beyond `limit` elements.
    pub fn read_f64_array(&self, path: &str, limit: usize) -> H5Result<Vec<f64>> {
        let d = self.dataset(path)?;
        self.check_1d(&d, path, limit)?;
        if d.size() == 0 {
            return Ok(Vec::new());
        }
        d.read_raw::<f64>()
            .map_err(|e| self.err(path, format!("cannot read as numbers: {e}")))
    }

    /// A 1-D integer dataset converted to i64, refused beyond `limit` elements.
    pub fn read_i64_array(&self, path: &str, limit: usize) -> H5Result<Vec<i64>> {
        let d = self.dataset(path)?;
        self.check_1d(&d, path, limit)?;
        if d.size() == 0 {
            return Ok(Vec::new());
        }
        d.read_raw::<i64>()
            .map_err(|e| self.err(path, format!("cannot read as integers: {e}")))
    }

    /// A 1-D string dataset, refused beyond `limit` elements.
    pub fn read_str_array(&self, path: &str, limit: usize) -> H5Result<Vec<String>> {
        let d = self.dataset(path)?;
        self.check_1d(&d, path, limit)?;
        if d.size() == 0 {
            return Ok(Vec::new());
        }
        let dtype = d
            .dtype()
            .and_then(|t| t.to_descriptor())
            .map_err(|e| self.err(path, e))?;
        let v = match dtype {
            TypeDescriptor::VarLenUnicode => d
                .read_raw::<VarLenUnicode>()
                .map(|v| v.iter().map(|s| s.to_string()).collect()),
            TypeDescriptor::VarLenAscii => d
                .read_raw::<VarLenAscii>()
                .map(|v| v.iter().map(|s| s.to_string()).collect()),
            other => return Err(self.err(path, format!("is {other}, expected strings"))),
        };
        v.map_err(|e| self.err(path, format!("cannot read: {e}")))
    }

    /// A 1-D `TimeSeriesReferenceVectorData` dataset: `(idx_start, count, absolute path)`.
    pub fn read_ts_refs(&self, path: &str, limit: usize) -> H5Result<Vec<(i32, i32, String)>> {
        let d = self.dataset(path)?;
        self.check_1d(&d, path, limit)?;
        if d.size() == 0 {
            return Ok(Vec::new());
        }
        let raw = d.read_raw::<TimeSeriesRef>().map_err(|e| {
            self.err(
                path,
                format!("cannot read as (idx_start, count, timeseries): {e}"),
            )
        })?;
        raw.iter()
            .enumerate()
            .map(|(i, r)| {
                let target = self.dereference(&r.timeseries, &format!("{path}[{i}]"))?;
                Ok((r.idx_start, r.count, target))
            })
            .collect()
    }

    /// A 1-D dataset of object references: the absolute paths they point to.
    pub fn read_refs(&self, path: &str, limit: usize) -> H5Result<Vec<String>> {
        let d = self.dataset(path)?;
        self.check_1d(&d, path, limit)?;
        if d.size() == 0 {
            return Ok(Vec::new());
        }
        let raw = d
            .read_raw::<ObjectReference1>()
            .map_err(|e| self.err(path, format!("cannot read as object references: {e}")))?;
        raw.iter()
            .enumerate()
            .map(|(i, r)| self.dereference(r, &format!("{path}[{i}]")))
            .collect()
    }

    /// The absolute path of the object `r` points to (`object` names where it was read).
    fn dereference(&self, r: &ObjectReference1, object: &str) -> H5Result<String> {
        let root = self.root()?;
        match r.dereference(&root) {
            Ok(ReferencedObject::Group(g)) => Ok(g.name()),
            Ok(ReferencedObject::Dataset(d)) => Ok(d.name()),
            Ok(ReferencedObject::Datatype(_)) => Err(self.err(
                object,
                "points to a named datatype, expected a group or dataset",
            )),
            Err(e) => Err(self.err(object, format!("dangling reference: {e}"))),
        }
    }

    /// Refuses a dataset that is not 1-D or holds more than `limit` elements.
    fn check_1d(&self, d: &Dataset, path: &str, limit: usize) -> H5Result<()> {
        let shape = d.shape();
        if shape.len() != 1 {
            return Err(self.err(path, format!("has shape {shape:?}, expected one dimension")));
        }
        if shape[0] > limit {
            return Err(self.err(
                path,
                format!(
                    "holds {} elements, more than the {limit} this reader accepts",
                    shape[0]
                ),
            ));
        }
        Ok(())
    }
}

/// `parent/name` of an object in `loc`, for messages.
fn at(loc: &Location, name: &str) -> String {
    let base = loc.name();
    if base.ends_with('/') {
        format!("{base}{name}")
    } else {
        format!("{base}/{name}")
    }
}

/// Splits `/a/b/c` into (`/a/b`, `c`); a top-level name's parent is `/`.
pub fn split_path(path: &str) -> (&str, &str) {
    match path.rsplit_once('/') {
        Some(("", name)) => ("/", name),
        Some((parent, name)) => (parent, name),
        None => ("/", path),
    }
}

fn unicode(s: &str) -> Result<VarLenUnicode, String> {
    s.parse::<VarLenUnicode>()
        .map_err(|e| format!("text {s:?} cannot be stored: {e}"))
}

fn ascii(s: &str) -> Result<VarLenAscii, String> {
    VarLenAscii::from_ascii(s).map_err(|e| format!("text {s:?} is not ASCII: {e}"))
}

/// The 8-byte signature HDF5 files start with (the superblock at offset 0).
pub const HDF5_SIGNATURE: [u8; 8] = [0x89, b'H', b'D', b'F', b'\r', b'\n', 0x1a, b'\n'];
