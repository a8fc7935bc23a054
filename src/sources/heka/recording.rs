//! From parsed trees to the in-memory [`Recording`].

use std::collections::BTreeMap;

use super::amp::{self, AmpState};
use super::bundle::BundleHeader;
use super::pgf::{self, Stimulation};
use super::pul::{self, GroupRec, SeriesRec, SweepRec, TraceRec};
use super::samples::{DataFormat, SampleLayout};
use super::tree::{Node, Tree, parse_tree};
use super::{ByteOrder, Error, HekaError, HekaOptions, ZeroLevel};
use crate::sources::quantized::{IntegerWidth, Quantization, SampleStorage};
use crate::sources::{
    AmplifierState, Group, RebuiltOutput, Recording, Series, SourceFormat, Sweep, Trace, TraceKind,
};

/// `TrDataKind` bit 0: samples are little-endian.
const KIND_LITTLE_ENDIAN: u16 = 1;
/// `TrDataKind` bit 3: the trace is an amplifier current monitor.
const KIND_IMON: u16 = 8;
/// `TrDataKind` bit 4: the trace is an amplifier voltage monitor.
const KIND_VMON: u16 = 16;

/// G-series of an untouched amplifier state (5 MΩ) — with C-slow = 1 pF it means "no C-slow
/// compensation was ever done" (heka-format.md §1.7, interpretation).
const DEFAULT_G_SERIES_S: f64 = 2e-7;
/// C-slow of an untouched amplifier state.
const DEFAULT_C_SLOW_F: f64 = 1e-12;

/// Guesses the role of a trace from its label, unit and `TrDataKind` bits.
///
/// The rule, in order (labels case-insensitive): unit `N` (newtons: nothing else on a rig
/// is measured in them, so the label does not matter) is the probe's [`TraceKind::Force`];
/// a label containing `stim`, `piezo`, `cmd` or
/// `command` is the piezo [`TraceKind::Command`]; one containing `photo`, `diode`, or
/// starting with `pd` is the [`TraceKind::Photodiode`]; unit `A` (or the Imon bit) is
/// [`TraceKind::Current`]; unit `V` with the Vmon bit or a label starting with `v` is the
/// membrane [`TraceKind::Voltage`]; anything else is [`TraceKind::Other`].
pub fn guess_trace_kind(label: &str, unit: &str, data_kind: u16) -> TraceKind {
    let l = label.to_ascii_lowercase();
    if unit == "N" {
        TraceKind::Force
    } else if ["stim", "piezo", "cmd", "command"]
        .iter()
        .any(|k| l.contains(k))
    {
        TraceKind::Command
    } else if l.contains("photo") || l.contains("diode") || l.starts_with("pd") {
        TraceKind::Photodiode
    } else if unit == "A" || (data_kind & KIND_IMON != 0 && unit.is_empty()) {
        TraceKind::Current
    } else if unit == "V" && (data_kind & KIND_VMON != 0 || l.starts_with('v')) {
        TraceKind::Voltage
    } else {
        TraceKind::Other
    }
}

/// The parsed trees of a bundle.
struct Trees<'a> {
    pul: Tree<'a>,
    pgf: Option<Tree<'a>>,
    amp: Option<Tree<'a>>,
}

fn sub_tree<'a>(
    file: &'a [u8],
    header: &BundleHeader,
    ext: &'static str,
    names: &[&'static str],
) -> Result<Option<Tree<'a>>, Error> {
    match header.item(ext) {
        None => Ok(None),
        Some(item) => {
            let bytes = &file[item.start..item.start + item.length];
            parse_tree(ext, names, bytes, item.start).map(Some)
        }
    }
}

/// Parses the header and the trees. The `.pul` tree is required; a damaged `.pgf` or
/// `.amp` is left out with a warning (the samples do not depend on them).
fn parse_trees<'a>(
    file: &'a [u8],
    name: &str,
    warnings: &mut Vec<String>,
) -> Result<(BundleHeader, Trees<'a>), Error> {
    let header = BundleHeader::parse(file)?;
    let pul =
        sub_tree(file, &header, ".pul", &pul::LEVEL_NAMES)?.ok_or(Error::MissingItem(".pul"))?;
    let mut optional = |ext: &'static str, names: &[&'static str]| {
        sub_tree(file, &header, ext, names).unwrap_or_else(|e| {
            warnings.push(format!("{name}: {e}: {ext} ignored (partial read)"));
            None
        })
    };
    let pgf = optional(".pgf", &pgf::LEVEL_NAMES);
    let amp = optional(".amp", &amp::LEVEL_NAMES);
    Ok((header, Trees { pul, pgf, amp }))
}

/// The `.pgf` stimulations of a bundle in file order (one per `.pul` series, counted across
/// groups), or an empty list when the bundle has no `.pgf`.
pub fn stimulations(file: &[u8], name: &str) -> Result<Vec<Stimulation>, HekaError> {
    let wrap = |source| HekaError {
        path: name.to_string(),
        source,
    };
    let header = BundleHeader::parse(file).map_err(wrap)?;
    let pgf = sub_tree(file, &header, ".pgf", &pgf::LEVEL_NAMES).map_err(wrap)?;
    Ok(pgf
        .map(|t| t.root.children.iter().map(Stimulation::from_node).collect())
        .unwrap_or_default())
}

/// Reads a whole bundle (`file` holds all its bytes; `name` is used in messages and as
/// [`Recording::path`]).
///
/// Field choices (heka-format.md §1.5–1.7, MODEL.md §3):
/// * samples: raw × `TrDataScaler`, then the zero level per [`HekaOptions::zero`];
///   unit `TrYUnit`, interval `TrXInterval`, first-sample time `TrXStart`;
/// * series resistance: 1/`TrGSeries` of the series' first trace (not `TrRsValue`, the
///   compensated part, which goes to metadata as `rs_value_mohm`), falling back to the
///   amplifier state's `GSeries`; C-slow: the amplifier state's `CSlow` (the trace copy
///   reads 0 in current clamp), falling back to `TrCSlow`; an untouched state
///   (5 MΩ with 1 pF) counts as "no compensation": both left empty, with a warning;
/// * amplifier state: the `.amp` state of `SeAmplStateRef` and `TrAmplIndex` when the
///   series copy is blank (v2x90.3+), else the copy in the series record;
/// * holding: voltage clamp → `VHold` of the state (or `TrTrHolding`), mV; current clamp →
///   no holding potential (`holding_mv` empty), the holding current `CCIHold` (or
///   `TrTrHolding`) in metadata `holding_current_pa`, `clamp_mode = current-clamp`;
/// * trace kinds: [`guess_trace_kind`];
/// * `rebuilt`: every `.pgf` channel's output rebuilt per sweep in its DAC unit, with its
///   DA channel number and whether it is the amplifier's own command; which one drives the
///   stimulator is the rig profile's choice (`RigSettings::stimulator_dac_channel`).
pub fn read_bundle(file: &[u8], name: &str, options: &HekaOptions) -> Result<Recording, HekaError> {
    let wrap = |source| HekaError {
        path: name.to_string(),
        source,
    };
    let mut warnings = Vec::new();
    let (header, trees) = parse_trees(file, name, &mut warnings).map_err(wrap)?;
    check_sample_budget(file.len(), &trees.pul.root).map_err(wrap)?;

    let stims: Vec<Stimulation> = trees
        .pgf
        .as_ref()
        .map(|t| t.root.children.iter().map(Stimulation::from_node).collect())
        .unwrap_or_default();
    let n_series: usize = trees
        .pul
        .root
        .children
        .iter()
        .map(|g| g.children.len())
        .sum();
    if trees.pgf.is_some() && stims.len() != n_series {
        warnings.push(format!(
            ".pgf has {} stimulations for {} .pul series: stimuli are matched by position",
            stims.len(),
            n_series
        ));
    }

    let first_sweep_time = trees
        .pul
        .root
        .children
        .iter()
        .flat_map(|g| g.children.iter())
        .flat_map(|s| s.children.iter())
        .map(|w| SweepRec(w.record).time())
        .filter(|t| t.is_finite())
        .fold(f64::INFINITY, f64::min);

    let mut groups = Vec::new();
    let mut series_counter = 0usize;
    for (gi, gnode) in trees.pul.root.children.iter().enumerate() {
        let grec = GroupRec(gnode.record);
        let mut group = Group {
            label: grec.label(),
            series: Vec::new(),
        };
        for (si, snode) in gnode.children.iter().enumerate() {
            let stim = stims.get(series_counter);
            series_counter += 1;
            let ctx = SeriesCtx {
                file,
                name,
                options,
                amp_root: trees.amp.as_ref().map(|t| &t.root),
                stim,
                first_sweep_time,
                path: (gi, si),
            };
            let series = read_series(&ctx, snode, &mut warnings).map_err(wrap)?;
            group.series.push(series);
        }
        groups.push(group);
    }

    let root = trees.pul.root.record;
    let mut metadata = BTreeMap::new();
    metadata.insert("software".into(), header.version.clone());
    metadata.insert(
        "pul_version".into(),
        root.i32(pul::root::VERSION).to_string(),
    );
    metadata.insert(
        "byte_order".into(),
        match trees.pul.order {
            ByteOrder::Little => "little-endian".into(),
            ByteOrder::Big => "big-endian".into(),
        },
    );
    let join = |t: &Tree<'_>| {
        t.level_sizes
            .iter()
            .map(|s| s.to_string())
            .collect::<Vec<_>>()
            .join(",")
    };
    metadata.insert("pul_level_sizes".into(), join(&trees.pul));
    if let Some(t) = &trees.pgf {
        metadata.insert("pgf_level_sizes".into(), join(t));
    }
    if let Some(t) = &trees.amp {
        metadata.insert("amp_level_sizes".into(), join(t));
        metadata.insert("amplifier".into(), amp::amplifier_name(&t.root));
    }
    if let Some(unix) = heka_to_unix_s(root.f64(pul::root::START_TIME)) {
        metadata.insert("start_time_unix_s".into(), format!("{unix:.3}"));
    }
    Ok(Recording {
        path: name.to_string(),
        format: SourceFormat::Patchmaster,
        groups,
        metadata,
        warnings,
    })
}

/// How every trace of a bundle stores its samples, indexed like the [`Recording`]
/// [`read_bundle`] makes of it (group, series, sweep, trace): the integer width, the scaler
/// and the zero level as `options` apply it; `None` for float samples. A writer stores the
/// integers with this scale and gives back the reader's samples bit for bit
/// ([`Quantization::integers`] checks every sample).
pub fn sample_storage(
    file: &[u8],
    name: &str,
    options: &HekaOptions,
) -> Result<SampleStorage, HekaError> {
    let wrap = |source| HekaError {
        path: name.to_string(),
        source,
    };
    let mut warnings = Vec::new();
    let (_, trees) = parse_trees(file, name, &mut warnings).map_err(wrap)?;
    let storage = |t: TraceRec<'_>| -> Option<Quantization> {
        let width = match DataFormat::from_code(t.data_format())? {
            DataFormat::Int16 => IntegerWidth::I16,
            DataFormat::Int32 => IntegerWidth::I32,
            DataFormat::Real32 | DataFormat::Real64 => return None,
        };
        let zero = t.zero_data();
        Some(Quantization {
            width,
            scale: t.data_scaler(),
            offset: match options.zero {
                ZeroLevel::Keep => 0.0,
                ZeroLevel::Subtract => -zero,
                ZeroLevel::Add => zero,
            },
        })
    };
    Ok(trees
        .pul
        .root
        .children
        .iter()
        .map(|g| {
            g.children
                .iter()
                .map(|s| {
                    s.children
                        .iter()
                        .map(|w| {
                            w.children
                                .iter()
                                .map(|t| storage(TraceRec(t.record)))
                                .collect()
                        })
                        .collect()
                })
                .collect()
        })
        .collect())
}

/// HEKA time (TimeFormat.txt) → Unix seconds, for current files.
fn heka_to_unix_s(stored: f64) -> Option<f64> {
    (stored.is_finite() && stored > 0.0).then_some(stored - 3_663_792_000.0)
}

/// Refuses files whose traces together claim more sample bytes than the file holds
/// (overlapping claims would let a small corrupt file demand gigabytes).
fn check_sample_budget(file_len: usize, root: &Node<'_>) -> Result<(), Error> {
    let mut claimed = 0usize;
    for trace in root
        .children
        .iter()
        .flat_map(|g| g.children.iter())
        .flat_map(|s| s.children.iter())
        .flat_map(|w| w.children.iter())
    {
        let t = TraceRec(trace.record);
        let width = DataFormat::from_code(t.data_format()).map_or(1, |f| f.width());
        let points = usize::try_from(t.data_points()).unwrap_or(0);
        claimed = claimed.saturating_add(points.saturating_mul(width));
    }
    if claimed > file_len {
        return Err(Error::SamplesExceedFile { claimed, file_len });
    }
    Ok(())
}

struct SeriesCtx<'a, 'b> {
    file: &'a [u8],
    name: &'b str,
    options: &'b HekaOptions,
    amp_root: Option<&'b Node<'a>>,
    stim: Option<&'b Stimulation>,
    first_sweep_time: f64,
    path: (usize, usize),
}

/// The amplifier state for one trace of a series, and where it came from.
fn state_for<'a>(
    ctx: &SeriesCtx<'a, '_>,
    srec: SeriesRec<'a>,
    trec: TraceRec<'_>,
) -> Option<(AmpState<'a>, &'static str)> {
    let local = srec.local_amplifier_state().map(AmpState);
    let local_usable = local.filter(|s| !s.is_blank());
    let from_amp = ctx.amp_root.and_then(|root| {
        (srec.ampl_state_ref() > 0)
            .then(|| amp::find_state(root, srec.ampl_state_ref(), trec.ampl_index()))
            .flatten()
    });
    match (local_usable, from_amp) {
        (Some(l), _) if srec.ampl_state_flag() > 0 => Some((l, "series record")),
        (_, Some(a)) => Some((a, ".amp tree")),
        (Some(l), None) => Some((l, "series record")),
        (None, None) => None,
    }
}

/// The amplifier numbers of one trace.
struct TraceAmp {
    series_resistance_mohm: Option<f64>,
    c_slow_pf: Option<f64>,
    holding_mv: Option<f64>,
    holding_current_pa: Option<f64>,
    rs_value_mohm: Option<f64>,
    rs_fraction: Option<f64>,
    current_clamp: bool,
    source: &'static str,
    untouched: bool,
}

fn positive(x: f64) -> Option<f64> {
    (x.is_finite() && x > 0.0).then_some(x)
}

fn trace_amp(ctx: &SeriesCtx<'_, '_>, srec: SeriesRec<'_>, trec: TraceRec<'_>) -> TraceAmp {
    let state = state_for(ctx, srec, trec);
    let g_series =
        positive(trec.g_series_s()).or_else(|| state.and_then(|(s, _)| positive(s.g_series_s())));
    let c_slow = state
        .and_then(|(s, _)| positive(s.c_slow_f()))
        .or_else(|| positive(trec.c_slow_f()));
    let current_clamp = trec.recording_mode() == pul::MODE_CCLAMP
        || state.is_some_and(|(s, _)| s.mode() == amp::MODE_CC);
    let untouched = g_series.is_some_and(|g| (g - DEFAULT_G_SERIES_S).abs() < 1e-12)
        && c_slow.is_some_and(|c| (c - DEFAULT_C_SLOW_F).abs() < 1e-18);
    let (holding_mv, holding_current_pa) = if current_clamp {
        let i = state
            .map(|(s, _)| s.cc_i_hold_a())
            .or_else(|| trec.holding())
            .filter(|x| x.is_finite());
        (None, i.map(|a| a * 1e12))
    } else {
        let v = state
            .map(|(s, _)| s.v_hold_v())
            .or_else(|| trec.holding())
            .filter(|x| x.is_finite());
        (v.map(|v| v * 1e3 + 0.0), None)
    };
    let rs_value = positive(trec.rs_value_ohm())
        .or_else(|| state.and_then(|(s, _)| positive(s.rs_value_ohm())));
    TraceAmp {
        series_resistance_mohm: if untouched {
            None
        } else {
            g_series.map(|g| 1e-6 / g)
        },
        c_slow_pf: if untouched {
            None
        } else {
            c_slow.map(|c| c * 1e12)
        },
        holding_mv,
        holding_current_pa,
        rs_value_mohm: rs_value.map(|r| r * 1e-6),
        rs_fraction: state
            .map(|(s, _)| s.rs_fraction())
            .filter(|f| f.is_finite()),
        current_clamp,
        source: state.map_or("trace record", |(_, src)| src),
        untouched,
    }
}

fn read_series(
    ctx: &SeriesCtx<'_, '_>,
    snode: &Node<'_>,
    warnings: &mut Vec<String>,
) -> Result<Series, Error> {
    let srec = SeriesRec(snode.record);
    let (gi, si) = ctx.path;
    let series_at = format!(".pul group {}, series {}", gi + 1, si + 1);
    let mut metadata = BTreeMap::new();
    metadata.insert("protocol".into(), srec.label());
    let comment = srec.comment();
    if !comment.is_empty() {
        metadata.insert("comment".into(), comment);
    }
    if let Some(unix) = heka_to_unix_s(srec.time()) {
        metadata.insert("series_time_unix_s".into(), format!("{unix:.3}"));
    }

    let mut amplifier = AmplifierState::default();
    let first_trace = snode
        .children
        .first()
        .and_then(|w| w.children.first())
        .map(|t| TraceRec(t.record));
    if let Some(trec) = first_trace {
        let a = trace_amp(ctx, srec, trec);
        amplifier = AmplifierState {
            series_resistance_mohm: a.series_resistance_mohm,
            c_slow_pf: a.c_slow_pf,
            holding_mv: a.holding_mv,
        };
        metadata.insert(
            "clamp_mode".into(),
            if a.current_clamp {
                "current-clamp"
            } else {
                "voltage-clamp"
            }
            .into(),
        );
        metadata.insert("amplifier_state_source".into(), a.source.into());
        if let Some(i) = a.holding_current_pa {
            metadata.insert("holding_current_pa".into(), format!("{i}"));
        }
        if let Some(r) = a.rs_value_mohm {
            metadata.insert("rs_value_mohm".into(), format!("{r}"));
        }
        if let Some(f) = a.rs_fraction {
            metadata.insert("rs_fraction".into(), format!("{f}"));
        }
        if a.untouched {
            warnings.push(format!(
                "{}: {series_at}: amplifier state reads the defaults G-series 5 MΩ, C-slow 1 pF \
                 (no compensation done): series resistance and C-slow left empty",
                ctx.name
            ));
        }
    }
    // Per-trace amplifier numbers when a sweep has several amplifiers (multipatch).
    if let Some(w) = snode.children.first() {
        let mut amps: Vec<u8> = w
            .children
            .iter()
            .map(|t| TraceRec(t.record).ampl_index())
            .collect();
        amps.sort_unstable();
        amps.dedup();
        if amps.len() > 1 {
            for t in &w.children {
                let trec = TraceRec(t.record);
                let a = trace_amp(ctx, srec, trec);
                let label = trec.label();
                if let Some(r) = a.series_resistance_mohm {
                    metadata.insert(
                        format!("trace.{label}.series_resistance_mohm"),
                        format!("{r}"),
                    );
                }
                if let Some(c) = a.c_slow_pf {
                    metadata.insert(format!("trace.{label}.c_slow_pf"), format!("{c}"));
                }
                if let Some(v) = a.holding_mv {
                    metadata.insert(format!("trace.{label}.holding_mv"), format!("{v}"));
                }
                if let Some(i) = a.holding_current_pa {
                    metadata.insert(format!("trace.{label}.holding_current_pa"), format!("{i}"));
                }
            }
        }
    }

    if let Some(st) = ctx.stim {
        metadata.insert("pgf_sweeps".into(), st.number_sweeps.to_string());
        if st.name != srec.label() {
            warnings.push(format!(
                "{}: {series_at}: label {:?} differs from its .pgf stimulation {:?}",
                ctx.name,
                srec.label(),
                st.name
            ));
        }
        let outputs: Vec<String> = st
            .channels
            .iter()
            .map(|c| {
                format!(
                    "DA {} ({}{})",
                    c.dac_channel,
                    c.dac_unit,
                    if c.use_stim_scale { ", amplifier" } else { "" }
                )
            })
            .collect();
        metadata.insert("pgf_outputs".into(), outputs.join(", "));
    }
    let mut sweeps = Vec::with_capacity(snode.children.len());
    let mut rebuild_warned = false;
    for (wi, wnode) in snode.children.iter().enumerate() {
        let wrec = SweepRec(wnode.record);
        let mut traces = Vec::with_capacity(wnode.children.len());
        for (ti, tnode) in wnode.children.iter().enumerate() {
            let at = format!("{series_at}, sweep {}, trace {}", wi + 1, ti + 1);
            let (trace, zero) =
                read_trace(ctx.file, TraceRec(tnode.record), ctx.options.zero, &at)?;
            if zero != 0.0 {
                metadata.insert(
                    format!("trace.{}.zero_data", trace.label),
                    format!("{zero}"),
                );
            }
            traces.push(trace);
        }
        let mut rebuilt = Vec::new();
        if let (Some(st), Some(first)) = (ctx.stim, traces.first()) {
            for (c, channel) in st.channels.iter().enumerate() {
                match st.rebuild(c, wi, first.sample_interval_s) {
                    Ok(samples) => {
                        if samples.len() != first.samples.len() && !rebuild_warned {
                            rebuild_warned = true;
                            warnings.push(format!(
                                "{}: {series_at}, sweep {}: rebuilt stimulus has {} samples, the traces {}",
                                ctx.name,
                                wi + 1,
                                samples.len(),
                                first.samples.len()
                            ));
                        }
                        rebuilt.push(RebuiltOutput {
                            dac_channel: i32::from(channel.dac_channel),
                            position: c + 1,
                            unit: channel.dac_unit.clone(),
                            amplifier_command: channel.use_stim_scale,
                            samples,
                        });
                    }
                    Err(e) => {
                        if !rebuild_warned {
                            rebuild_warned = true;
                            warnings.push(format!(
                                "{}: {series_at}: .pgf channel {} (DA {}): stimulus not rebuilt: {e}",
                                ctx.name,
                                c + 1,
                                channel.dac_channel
                            ));
                        }
                    }
                }
            }
        }
        let label = match wrec.label() {
            l if l.is_empty() => format!("sweep {}", wi + 1),
            l => l,
        };
        let t = wrec.time();
        let start_s = if t.is_finite() && ctx.first_sweep_time.is_finite() {
            t - ctx.first_sweep_time
        } else {
            0.0
        };
        sweeps.push(Sweep {
            label,
            start_s,
            traces,
            rebuilt,
            gaps: Vec::new(),
        });
    }

    Ok(Series {
        label: srec.label(),
        sweeps,
        amplifier,
        metadata,
    })
}

/// Reads one trace; returns it and its `TrZeroData`.
fn read_trace(
    file: &[u8],
    t: TraceRec<'_>,
    zero: ZeroLevel,
    at: &str,
) -> Result<(Trace, f64), Error> {
    let bad = |field: &'static str, found: String, expected: &str| Error::BadField {
        at: at.to_string(),
        field,
        found,
        expected: expected.to_string(),
    };
    let format = DataFormat::from_code(t.data_format()).ok_or_else(|| {
        bad(
            "TrDataFormat",
            t.data_format().to_string(),
            "0 (int16), 1 (int32), 2 (real32) or 3 (real64)",
        )
    })?;
    let offset = usize::try_from(t.data_offset())
        .map_err(|_| bad("TrData", t.data_offset().to_string(), "a byte offset ≥ 0"))?;
    let points = usize::try_from(t.data_points())
        .map_err(|_| bad("TrDataPoints", t.data_points().to_string(), "a count ≥ 0"))?;
    let interleave_size = usize::try_from(t.interleave_size())
        .map_err(|_| bad("TrInterleaveSize", t.interleave_size().to_string(), "≥ 0"))?;
    let interleave_skip = usize::try_from(t.interleave_skip())
        .map_err(|_| bad("TrInterleaveSkip", t.interleave_skip().to_string(), "≥ 0"))?;
    let scaler = t.data_scaler();
    if !scaler.is_finite() {
        return Err(bad("TrDataScaler", scaler.to_string(), "a finite factor"));
    }
    let interval = t.x_interval_s();
    if !(interval.is_finite() && interval > 0.0) {
        return Err(bad(
            "TrXInterval",
            interval.to_string(),
            "a sample interval > 0 s",
        ));
    }
    let zero_data = t.zero_data();
    if !zero_data.is_finite() {
        return Err(bad("TrZeroData", zero_data.to_string(), "a finite level"));
    }
    let t0 = t.x_start_s();
    let order = if t.data_kind() & KIND_LITTLE_ENDIAN != 0 {
        ByteOrder::Little
    } else {
        ByteOrder::Big
    };
    let layout = SampleLayout {
        offset,
        points,
        format,
        order,
        interleave_size,
        interleave_skip,
        scaler,
    };
    let mut samples = layout.decode(file, at)?;
    // Stored floats may be NaN, and a huge scaler overflows any format.
    if let Some(k) = samples.iter().position(|v| !v.is_finite()) {
        return Err(bad(
            "sample",
            format!("{} at index {k}", samples[k]),
            "a finite value (raw × TrDataScaler)",
        ));
    }
    match zero {
        ZeroLevel::Keep => {}
        ZeroLevel::Subtract => samples.iter_mut().for_each(|v| *v -= zero_data),
        ZeroLevel::Add => samples.iter_mut().for_each(|v| *v += zero_data),
    }
    let label = t.label();
    let unit = t.y_unit();
    let kind = guess_trace_kind(&label, &unit, t.data_kind());
    Ok((
        Trace {
            label,
            unit,
            kind,
            sample_interval_s: interval,
            t0_s: if t0.is_finite() { t0 } else { 0.0 },
            samples,
        },
        zero_data,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trace_kind_rule() {
        assert_eq!(guess_trace_kind("I-mon", "A", 0x9), TraceKind::Current);
        assert_eq!(guess_trace_kind("Imon-1", "A", 0), TraceKind::Current);
        assert_eq!(guess_trace_kind("V-mon", "V", 0x11), TraceKind::Voltage);
        assert_eq!(guess_trace_kind("Vmon-3", "V", 0), TraceKind::Voltage);
        assert_eq!(guess_trace_kind("Stim", "V", 0), TraceKind::Command);
        assert_eq!(guess_trace_kind("piezo cmd", "V", 0), TraceKind::Command);
        assert_eq!(guess_trace_kind("PD", "V", 0), TraceKind::Photodiode);
        assert_eq!(
            guess_trace_kind("Photodiode", "V", 0),
            TraceKind::Photodiode
        );
        assert_eq!(guess_trace_kind("Temp", "°C", 0), TraceKind::Other);
        assert_eq!(guess_trace_kind("Force", "N", 0), TraceKind::Force);
        assert_eq!(guess_trace_kind("Adc-3", "N", 0), TraceKind::Force);
        assert_eq!(guess_trace_kind("force cmd", "N", 0), TraceKind::Force);
        assert_eq!(guess_trace_kind("Force", "V", 0), TraceKind::Other);
        assert_eq!(guess_trace_kind("Adc-2", "V", 0), TraceKind::Other);
    }
}
