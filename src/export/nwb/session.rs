//! The file-level metadata of an export: session start, subject, lab, the protocol files
//! and the rig, from the first recording and the lab's metadata sheet.

use std::path::Path;

use crate::analysis::MetadataSheet;
use crate::sources::nwb::SubjectInfo;
use crate::sources::{Recording, SourceFormat};

/// The species every export declares.
pub const SPECIES: &str = "Caenorhabditis elegans";

/// ISO 8601 (UTC, `+00:00`) of a Unix time in seconds, to the microsecond.
pub fn iso8601_utc(unix_s: f64) -> String {
    let micros = (unix_s * 1e6).round() as i64;
    let secs = micros.div_euclid(1_000_000);
    let frac = micros.rem_euclid(1_000_000);
    let days = secs.div_euclid(86_400);
    let rem = secs.rem_euclid(86_400);
    let (y, m, d) = civil_from_days(days);
    let (hh, mm, ss) = (rem / 3600, (rem % 3600) / 60, rem % 60);
    if frac == 0 {
        format!("{y:04}-{m:02}-{d:02}T{hh:02}:{mm:02}:{ss:02}+00:00")
    } else {
        format!("{y:04}-{m:02}-{d:02}T{hh:02}:{mm:02}:{ss:02}.{frac:06}+00:00")
    }
}

/// (year, month, day) of days since 1970-01-01 in the proleptic Gregorian calendar
/// (H. Hinnant's `civil_from_days`).
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    (if m <= 2 { y + 1 } else { y }, m, d)
}

/// Where a recording's start time came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StartSource {
    /// The file's own start time (Patchmaster's root `StartTime`).
    File,
    /// The time of its first series.
    FirstSeries,
    /// The file's modification time: the file stores none (MCAP sessions).
    Modified,
}

impl StartSource {
    /// Whether the time is one the recording states (not the file system's).
    pub fn is_stored(self) -> bool {
        self != StartSource::Modified
    }

    /// In words, for the report.
    pub fn describe(self) -> &'static str {
        match self {
            StartSource::File => "the file's start time",
            StartSource::FirstSeries => "the first series' start time",
            StartSource::Modified => "the file's modification time (it stores no start time)",
        }
    }
}

/// When a recording started, Unix s, and where that came from: the file's own start time,
/// else its first series' time, else the file's modification time.
pub fn start_time_unix_s(recording: &Recording, file: &Path) -> (Option<f64>, StartSource) {
    let parse = |v: Option<&String>| {
        v.and_then(|t| t.parse::<f64>().ok())
            .filter(|t| t.is_finite())
    };
    if let Some(t) = parse(recording.metadata.get("start_time_unix_s")) {
        return (Some(t), StartSource::File);
    }
    let first_series = recording
        .all_series()
        .find_map(|(_, s)| parse(s.metadata.get("series_time_unix_s")));
    if let Some(t) = first_series {
        return (Some(t), StartSource::FirstSeries);
    }
    let modified = std::fs::metadata(file)
        .and_then(|m| m.modified())
        .ok()
        .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
        .map(|d| d.as_secs_f64());
    (modified, StartSource::Modified)
}

/// The NWB sex of a metadata-sheet value for C. elegans (`XX` hermaphrodite, `XO` male), or
/// None when the value says neither.
pub fn c_elegans_sex(value: &str) -> Option<&'static str> {
    match value.trim().to_ascii_lowercase().as_str() {
        "xx" | "h" | "herm" | "hermaphrodite" => Some("XX"),
        "xo" | "m" | "male" => Some("XO"),
        _ => None,
    }
}

/// What the sheet says about the subject and the session, by column (matched as
/// `MetadataSheet::column` does: `Strain`, `Age`, `Stage`, `Sex`, `Genotype`, `Worm`,
/// `Lab`, `Institution`, `Experimenter`, `Experiment`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SheetFields {
    /// Strain (`Strain`).
    pub strain: Option<String>,
    /// Age, ISO 8601 (`Age`).
    pub age: Option<String>,
    /// Developmental stage (`Stage`).
    pub stage: Option<String>,
    /// Sex as written (`Sex`).
    pub sex: Option<String>,
    /// Genotype (`Genotype`).
    pub genotype: Option<String>,
    /// The worm's identifier (`Worm`, `Subject`, `Animal`).
    pub worm: Option<String>,
    /// Lab (`Lab`).
    pub lab: Option<String>,
    /// Institution (`Institution`).
    pub institution: Option<String>,
    /// Experimenter (`Experimenter`, `Recorded by`).
    pub experimenter: Option<String>,
    /// What the experiment was (`Experiment`, `Experiment description`).
    pub experiment: Option<String>,
}

impl SheetFields {
    /// The fields of `row` of `sheet` (empty cells are None).
    pub fn of_row(sheet: &MetadataSheet, row: &[String]) -> SheetFields {
        let get = |names: &[&str]| {
            names
                .iter()
                .find_map(|n| {
                    let key = crate::analysis::normalize_header(n);
                    // Whole names only: a prefix match (`age` of `agent`) would mislead.
                    sheet
                        .headers
                        .iter()
                        .position(|h| crate::analysis::normalize_header(h) == key)
                })
                .and_then(|i| row.get(i))
                .map(|v| v.trim().to_string())
                .filter(|v| !v.is_empty())
        };
        SheetFields {
            strain: get(&["strain"]),
            age: get(&["age"]),
            stage: get(&["stage", "developmental stage"]),
            sex: get(&["sex"]),
            genotype: get(&["genotype"]),
            worm: get(&["worm", "worm id", "subject", "subject id", "animal"]),
            lab: get(&["lab"]),
            institution: get(&["institution"]),
            experimenter: get(&["experimenter", "recorded by"]),
            experiment: get(&["experiment", "experiment description"]),
        }
    }
}

/// The subject of an export of `first` (its file, read as `recording`): the sheet's fields
/// where given, *C. elegans*, the worm's id (the sheet's, else the file's stem), and
/// warnings for what NWB archives require and the export does not know.
pub fn subject(file: &Path, fields: &SheetFields, warnings: &mut Vec<String>) -> SubjectInfo {
    let sex = match fields.sex.as_deref() {
        Some(v) => match c_elegans_sex(v) {
            Some(s) => Some(s.to_string()),
            None => {
                warnings.push(format!(
                    "subject sex {v:?}: NWB best practice for C. elegans is XX (hermaphrodite) \
                     or XO (male); written as given"
                ));
                Some(v.to_string())
            }
        },
        None => {
            warnings.push(
                "subject sex unknown: NWB archives (DANDI) require it; give a Sex column \
                 (hermaphrodite/XX, male/XO) in --metadata"
                    .into(),
            );
            None
        }
    };
    if fields.age.is_none() {
        warnings.push(
            "subject age unknown: NWB archives (DANDI) require it; give an Age column \
             (ISO 8601 duration from hatching, e.g. P3D, or a range P2D/P3D) in --metadata"
                .into(),
        );
    }
    let stem = file
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_else(|| "worm".into());
    SubjectInfo {
        subject_id: fields.worm.clone().unwrap_or(stem),
        species: SPECIES.into(),
        strain: fields.strain.clone(),
        sex,
        age: fields.age.clone(),
        description: fields
            .stage
            .as_ref()
            .map(|s| format!("developmental stage: {s}")),
        genotype: fields.genotype.clone(),
    }
}

/// The amplifier's name and maker as the recording states them.
pub fn amplifier(recording: &Recording) -> (String, Option<String>) {
    match recording.format {
        SourceFormat::Patchmaster => (
            recording
                .metadata
                .get("amplifier")
                .cloned()
                .unwrap_or_else(|| "HEKA amplifier (model not stated by the file)".into()),
            Some("HEKA".into()),
        ),
        _ => (
            recording
                .metadata
                .get("amplifier")
                .cloned()
                .unwrap_or_else(|| "patch-clamp amplifier (model not stated by the file)".into()),
            None,
        ),
    }
}

/// The protocol files of an MCAP session (its `protocol/…` attachments, as text), in file
/// order; empty for other formats or a file cut off before them.
pub fn protocol_attachments(file: &Path) -> Vec<(String, String)> {
    use std::io::Read;

    use crate::sources::mcap_session::{
        DEFAULT_RECORD_LIMIT, PROTOCOL_ATTACHMENT_PREFIX, RecordReader,
    };
    let mut head = [0u8; 8];
    let is_mcap = std::fs::File::open(file)
        .and_then(|mut f| f.read_exact(&mut head))
        .is_ok_and(|()| head.as_slice() == mcap::MAGIC);
    let Ok(f) = std::fs::File::open(file) else {
        return Vec::new();
    };
    if !is_mcap {
        return Vec::new();
    }
    let mut out = Vec::new();
    for record in RecordReader::new(std::io::BufReader::new(f), DEFAULT_RECORD_LIMIT) {
        let Ok(record) = record else { break };
        if let mcap::records::Record::Attachment { header, data, .. } = record
            && header.name.starts_with(PROTOCOL_ATTACHMENT_PREFIX)
        {
            out.push((header.name, String::from_utf8_lossy(&data).to_string()));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iso8601_matches_known_dates() {
        // Independent values: `date -u -d @0`, `date -u -d @951782400` (a leap day),
        // `date -u -d @1559649600.25`.
        assert_eq!(iso8601_utc(0.0), "1970-01-01T00:00:00+00:00");
        assert_eq!(iso8601_utc(951_782_400.0), "2000-02-29T00:00:00+00:00");
        assert_eq!(
            iso8601_utc(1_559_649_600.25),
            "2019-06-04T12:00:00.250000+00:00"
        );
        assert_eq!(iso8601_utc(-1.0), "1969-12-31T23:59:59+00:00");
    }

    #[test]
    fn sheet_sex_maps_to_the_c_elegans_spelling() {
        assert_eq!(c_elegans_sex("Hermaphrodite"), Some("XX"));
        assert_eq!(c_elegans_sex(" male "), Some("XO"));
        assert_eq!(c_elegans_sex("F"), None);
        let mut w = Vec::new();
        let s = subject(Path::new("x/cell7.dat"), &SheetFields::default(), &mut w);
        assert_eq!(s.subject_id, "cell7");
        assert_eq!(s.species, SPECIES);
        assert!(s.sex.is_none() && s.age.is_none());
        assert_eq!(w.len(), 2, "{w:?}");
    }
}
