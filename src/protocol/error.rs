//! Why a protocol file was refused: one error enum, every message naming the file, the line
//! and the field, and what was expected.

use std::fmt;

/// Where in a protocol file something is: the file, the line (1-based) and the table
/// (`segment 2 (step)`, `[sweeps]`, `top level`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Location {
    /// The file (or the origin given to `from_toml_str`).
    pub origin: String,
    /// 1-based line number.
    pub line: usize,
    /// The table the field is in.
    pub table: String,
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: line {}: {}", self.origin, self.line, self.table)
    }
}

/// Why a protocol was refused.
#[derive(Debug, thiserror::Error)]
pub enum ProtocolError {
    /// The file could not be read.
    #[error("{path}: cannot read protocol file: {source}")]
    Io {
        /// The protocol file.
        path: String,
        /// The underlying I/O error.
        source: std::io::Error,
    },
    /// The text is not valid TOML.
    #[error("{origin}: line {line}, column {column}: not valid TOML: {message}")]
    Syntax {
        /// The protocol file.
        origin: String,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// The TOML parser's message.
        message: String,
    },
    /// A key the format does not have.
    #[error("{at}: unknown key `{key}`; expected one of {expected}")]
    UnknownKey {
        /// Where.
        at: Box<Location>,
        /// The key found.
        key: String,
        /// The keys allowed there.
        expected: String,
    },
    /// A required field is absent.
    #[error("{at}: missing field `{field}` ({expected})")]
    MissingField {
        /// Where (the line of the table).
        at: Box<Location>,
        /// The field.
        field: String,
        /// What it is.
        expected: String,
    },
    /// A value of the wrong TOML type.
    #[error("{at}: `{field}` is a {found}; expected {expected}")]
    WrongType {
        /// Where.
        at: Box<Location>,
        /// The field.
        field: String,
        /// The TOML type found.
        found: &'static str,
        /// The type expected.
        expected: &'static str,
    },
    /// A segment `kind` the format does not have.
    #[error(
        "{at}: unknown segment kind {found:?}; expected one of \"hold\", \"step\", \"ramp\", \"sine\""
    )]
    UnknownKind {
        /// Where.
        at: Box<Location>,
        /// The kind found.
        found: String,
    },
    /// A `clamp` the format does not have.
    #[error("{at}: unknown clamp {found:?}; expected \"displacement\" or \"force\"")]
    UnknownClamp {
        /// Where.
        at: Box<Location>,
        /// The clamp found.
        found: String,
    },
    /// A key in the other clamp's unit (`to_um` in a force-clamp protocol, `to_un` in a
    /// displacement-clamp one).
    #[error("{at}: `{key}` does not fit clamp = \"{}\": write `{expected}` ({})", .clamp.name(), .clamp.unit())]
    WrongClampUnit {
        /// Where.
        at: Box<Location>,
        /// The key found.
        key: String,
        /// The protocol's clamp.
        clamp: super::Clamp,
        /// The key to write instead.
        expected: String,
    },
    /// Two keys that exclude each other.
    #[error("{at}: `{field}` and `{other}` both given; give one of them")]
    Conflict {
        /// Where.
        at: Box<Location>,
        /// One key.
        field: String,
        /// The other.
        other: String,
    },
    /// A negative (or zero) duration.
    #[error("{at}: {field} = {value}{sweep}: a duration must be positive (ms)")]
    NegativeDuration {
        /// Where.
        at: Box<Location>,
        /// The field.
        field: String,
        /// The value found (after sweep variation).
        value: f64,
        /// `" in sweep N"` when a sweep variation produced it, else empty.
        sweep: String,
    },
    /// A depth beyond the stack's travel.
    #[error(
        "{at}: {field} = {value}{sweep}: reaches {reach_um} µm, beyond the stack's {travel_um} µm travel (expected 0 ≤ depth ≤ {travel_um} µm)"
    )]
    BeyondTravel {
        /// Where.
        at: Box<Location>,
        /// The field.
        field: String,
        /// The value found.
        value: f64,
        /// The depth reached (a sine's peak, or the value itself).
        reach_um: f64,
        /// The rig's travel.
        travel_um: f64,
        /// `" in sweep N"` when a sweep variation produced it, else empty.
        sweep: String,
    },
    /// Any other value outside its range.
    #[error("{at}: {field} = {value}{sweep}: expected {expected}")]
    OutOfRange {
        /// Where.
        at: Box<Location>,
        /// The field.
        field: String,
        /// The value found.
        value: f64,
        /// What was expected.
        expected: String,
        /// `" in sweep N"` when a sweep variation produced it, else empty.
        sweep: String,
    },
    /// A sweep variation that cannot apply.
    #[error("{at}: {message}")]
    BadVary {
        /// Where.
        at: Box<Location>,
        /// What is wrong.
        message: String,
    },
    /// The protocol would sample to more values than allowed.
    #[error(
        "{origin}: {samples} samples ({sweeps} sweeps of {sweep_ms} ms at {rate_hz} Hz); at most {max} allowed"
    )]
    TooLarge {
        /// The protocol file.
        origin: String,
        /// Samples requested in total.
        samples: f64,
        /// Sweeps.
        sweeps: usize,
        /// Longest sweep, ms.
        sweep_ms: f64,
        /// Sample rate, Hz.
        rate_hz: f64,
        /// The cap.
        max: usize,
    },
}
