//! Which recorded trace plays which role on the rig: the rig profile's trace layout.
//!
//! The readers guess each trace's role from its label and unit
//! (`sources::heka::guess_trace_kind`). A rig that labels its traces otherwise — the lab's
//! analysis code picks them by position: 1 = probe current (A), 2 = the stimulus command's
//! efference copy (V), 3 = the photodiode (V) — says so in its profile's `[rig.traces]`
//! table or with `--trace current=1,command=2,photodiode=3` (a force transducer's trace,
//! unit N, is `force=4` or `force=LABEL`), and [`apply_layout`] re-tags
//! the recording's traces accordingly, checking each chosen trace's unit against its role.

use serde::{Deserialize, Serialize};

use crate::sources::{Recording, Sweep, TraceKind};

/// A role a trace can be given by the rig profile.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TraceRole {
    /// The membrane (probe) current, A.
    Current,
    /// The piezo-stack command (or its efference copy), V.
    Command,
    /// The photodiode's reading of the probe motion, V.
    Photodiode,
    /// The membrane voltage, V.
    Voltage,
    /// The force on the probe, N (what `fit pressure` reads from a recording).
    Force,
}

impl TraceRole {
    /// All roles, in the order they are listed.
    pub const ALL: [TraceRole; 5] = [
        TraceRole::Current,
        TraceRole::Command,
        TraceRole::Photodiode,
        TraceRole::Voltage,
        TraceRole::Force,
    ];

    /// The role's name in profiles and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            TraceRole::Current => "current",
            TraceRole::Command => "command",
            TraceRole::Photodiode => "photodiode",
            TraceRole::Voltage => "voltage",
            TraceRole::Force => "force",
        }
    }

    /// The unit a trace of this role must carry unless the profile says otherwise.
    pub fn default_unit(self) -> &'static str {
        match self {
            TraceRole::Current => "A",
            TraceRole::Force => "N",
            _ => "V",
        }
    }

    /// The trace kind of the recording model.
    pub fn kind(self) -> TraceKind {
        match self {
            TraceRole::Current => TraceKind::Current,
            TraceRole::Command => TraceKind::Command,
            TraceRole::Photodiode => TraceKind::Photodiode,
            TraceRole::Voltage => TraceKind::Voltage,
            TraceRole::Force => TraceKind::Force,
        }
    }
}

/// How the profile picks one trace of a sweep: by position from 1, or by label (case
/// insensitive), with the unit it must carry; or says the rig records no such trace.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TraceSpec {
    /// Position of the trace in its sweep, from 1.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub position: Option<usize>,
    /// Label of the trace as the file stores it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub label: Option<String>,
    /// Unit the trace must carry (default: `A` for the current, `N` for the force, `V`
    /// otherwise).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub unit: Option<String>,
    /// The rig records no trace of this role (a guessed one is ignored).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub none: bool,
}

impl TraceSpec {
    /// The trace at `position` (from 1).
    pub fn at(position: usize) -> TraceSpec {
        TraceSpec {
            position: Some(position),
            ..TraceSpec::default()
        }
    }

    fn describe(&self) -> String {
        match (&self.position, &self.label, self.none) {
            (_, _, true) => "none".to_string(),
            (Some(p), _, _) => p.to_string(),
            (None, Some(l), _) => l.clone(),
            (None, None, _) => "?".to_string(),
        }
    }
}

/// The trace layout of a rig profile: a spec per role; a role left out keeps the reader's
/// guess.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TraceLayout {
    /// The membrane current.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub current: Option<TraceSpec>,
    /// The stimulus command (or its efference copy).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub command: Option<TraceSpec>,
    /// The photodiode.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub photodiode: Option<TraceSpec>,
    /// The membrane voltage.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub voltage: Option<TraceSpec>,
    /// The force on the probe.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub force: Option<TraceSpec>,
}

impl TraceLayout {
    /// Whether no role is specified (every trace keeps its guessed role).
    pub fn is_empty(&self) -> bool {
        TraceRole::ALL.iter().all(|&r| self.spec(r).is_none())
    }

    /// The spec of `role`, if given.
    pub fn spec(&self, role: TraceRole) -> Option<&TraceSpec> {
        match role {
            TraceRole::Current => self.current.as_ref(),
            TraceRole::Command => self.command.as_ref(),
            TraceRole::Photodiode => self.photodiode.as_ref(),
            TraceRole::Voltage => self.voltage.as_ref(),
            TraceRole::Force => self.force.as_ref(),
        }
    }

    fn spec_mut(&mut self, role: TraceRole) -> &mut Option<TraceSpec> {
        match role {
            TraceRole::Current => &mut self.current,
            TraceRole::Command => &mut self.command,
            TraceRole::Photodiode => &mut self.photodiode,
            TraceRole::Voltage => &mut self.voltage,
            TraceRole::Force => &mut self.force,
        }
    }

    /// This layout with every role `overrides` specifies replaced by its spec there.
    pub fn overridden_by(&self, overrides: &TraceLayout) -> TraceLayout {
        let mut out = self.clone();
        for role in TraceRole::ALL {
            if let Some(spec) = overrides.spec(role) {
                *out.spec_mut(role) = Some(spec.clone());
            }
        }
        out
    }

    /// The layout in `--trace` syntax (`current=1,command=2,photodiode=none`); units are
    /// written as `role=1:A` when the profile names one.
    pub fn to_overrides(&self) -> String {
        TraceRole::ALL
            .iter()
            .filter_map(|&r| {
                let spec = self.spec(r)?;
                let unit = spec
                    .unit
                    .as_ref()
                    .map(|u| format!(":{u}"))
                    .unwrap_or_default();
                Some(format!("{}={}{unit}", r.name(), spec.describe()))
            })
            .collect::<Vec<_>>()
            .join(",")
    }
}

/// Why a trace layout was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LayoutError {
    /// `--trace` text that does not parse.
    #[error("--trace {text:?}: {problem}")]
    Syntax {
        /// The text given.
        text: String,
        /// What is wrong with it.
        problem: String,
    },
    /// A spec that names neither a position nor a label.
    #[error("[rig.traces] {role}: give position = N (from 1), label = \"…\" or none = true")]
    Empty {
        /// The role.
        role: &'static str,
    },
    /// The trace chosen for a role carries a unit that contradicts it.
    #[error("{0}")]
    UnitMismatch(Box<UnitMismatch>),
}

/// A trace chosen for a role whose unit contradicts it (boxed in [`LayoutError`]).
#[derive(Debug, Clone, PartialEq)]
pub struct UnitMismatch {
    /// The recording.
    pub file: String,
    /// Cell, series and sweep.
    pub at: String,
    /// Position of the trace, from 1.
    pub position: usize,
    /// Its label.
    pub label: String,
    /// The role.
    pub role: &'static str,
    /// The unit found.
    pub found: String,
    /// The unit expected.
    pub expected: String,
}

impl std::fmt::Display for UnitMismatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}: {}: trace {} {:?} is the {} by the rig profile, but its unit is {:?} where \
             {:?} was expected (check the profile's [rig.traces] or --trace)",
            self.file, self.at, self.position, self.label, self.role, self.found, self.expected
        )
    }
}

/// Parses `--trace current=1,command=2,photodiode=3` (a number is a position from 1, other
/// text a label, `none` says the rig records no such trace; `:UNIT` after either sets the
/// expected unit).
pub fn parse_trace_overrides(text: &str) -> Result<TraceLayout, LayoutError> {
    let syntax = |problem: String| LayoutError::Syntax {
        text: text.to_string(),
        problem,
    };
    let mut layout = TraceLayout::default();
    for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let (role, value) = part
            .split_once('=')
            .ok_or_else(|| syntax(format!("{part:?}: expected ROLE=POSITION or ROLE=LABEL")))?;
        let role = TraceRole::ALL
            .into_iter()
            .find(|r| r.name() == role.trim())
            .ok_or_else(|| {
                syntax(format!(
                    "unknown role {:?}: expected current, command, photodiode, voltage or force",
                    role.trim()
                ))
            })?;
        let (value, unit) = match value.rsplit_once(':') {
            Some((v, u)) if !u.trim().is_empty() => (v.trim(), Some(u.trim().to_string())),
            _ => (value.trim(), None),
        };
        let spec = if value.eq_ignore_ascii_case("none") {
            TraceSpec {
                none: true,
                ..TraceSpec::default()
            }
        } else if let Ok(p) = value.parse::<usize>() {
            if p == 0 {
                return Err(syntax(format!("{}=0: positions count from 1", role.name())));
            }
            TraceSpec {
                position: Some(p),
                unit,
                ..TraceSpec::default()
            }
        } else if value.is_empty() {
            return Err(syntax(format!("{}: no position or label", role.name())));
        } else {
            TraceSpec {
                label: Some(value.to_string()),
                unit,
                ..TraceSpec::default()
            }
        };
        if layout.spec(role).is_some() {
            return Err(syntax(format!("{} is given twice", role.name())));
        }
        *layout.spec_mut(role) = Some(spec);
    }
    Ok(layout)
}

/// Re-tags the traces of every sweep of `recording` by `layout`. A role the layout names
/// goes to the trace it picks (and to no other trace); a trace whose unit contradicts its
/// role is refused with the trace, the unit found and the unit expected. A trace the layout
/// picks by position for the command or the photodiode that the file itself marks as the
/// amplifier's voltage monitor is not taken (the amplifier's own command is never a
/// stimulus): the role stays empty and a warning says why. A position a sweep does not have
/// leaves the role empty in that sweep.
pub fn apply_layout(recording: &mut Recording, layout: &TraceLayout) -> Result<(), LayoutError> {
    check_layout(layout)?;
    if layout.is_empty() {
        return Ok(());
    }
    let file = recording.path.clone();
    let mut warnings = Vec::new();
    for (g, group) in recording.groups.iter_mut().enumerate() {
        for (s, series) in group.series.iter_mut().enumerate() {
            let mut warned = false;
            for (w, sweep) in series.sweeps.iter_mut().enumerate() {
                layout_sweep(&file, layout, (g, s, w), sweep, &mut warned, &mut warnings)?;
            }
        }
    }
    recording.warnings.extend(warnings);
    Ok(())
}

/// Re-tags the traces of one sweep (cell `g`, series `s`, sweep `w`, from 0) of the
/// recording `file` by `layout`, as [`apply_layout`] does for every sweep of a recording:
/// for readers that hand out one sweep at a time. Returns the warnings.
pub fn apply_layout_to_sweep(
    file: &str,
    layout: &TraceLayout,
    at: (usize, usize, usize),
    sweep: &mut Sweep,
) -> Result<Vec<String>, LayoutError> {
    check_layout(layout)?;
    let mut warnings = Vec::new();
    if !layout.is_empty() {
        layout_sweep(file, layout, at, sweep, &mut false, &mut warnings)?;
    }
    Ok(warnings)
}

/// A layout that names a role without saying which trace is an error.
fn check_layout(layout: &TraceLayout) -> Result<(), LayoutError> {
    for role in TraceRole::ALL {
        if let Some(spec) = layout.spec(role)
            && !spec.none
            && spec.position.is_none()
            && spec.label.is_none()
        {
            return Err(LayoutError::Empty { role: role.name() });
        }
    }
    Ok(())
}

/// One sweep of [`apply_layout`]; `warned`: the series' voltage-monitor warning was given.
fn layout_sweep(
    file: &str,
    layout: &TraceLayout,
    at: (usize, usize, usize),
    sweep: &mut Sweep,
    warned: &mut bool,
    warnings: &mut Vec<String>,
) -> Result<(), LayoutError> {
    let (g, s, w) = at;
    let at = format!("cell {} series {} sweep {}", g + 1, s + 1, w + 1);
    let file = file.to_string();
    // Pick first, then re-tag, so that one role's guess does not hide another's.
    let mut picks: Vec<(TraceRole, Option<usize>)> = Vec::new();
    for role in TraceRole::ALL {
        let Some(spec) = layout.spec(role) else {
            continue;
        };
        let index = if spec.none {
            None
        } else if let Some(p) = spec.position {
            (p >= 1 && p <= sweep.traces.len()).then(|| p - 1)
        } else {
            let label = spec.label.as_deref().unwrap_or_default();
            sweep
                .traces
                .iter()
                .position(|t| t.label.eq_ignore_ascii_case(label))
        };
        let index = match index {
            Some(i)
                if spec.position.is_some()
                    && matches!(role, TraceRole::Command | TraceRole::Photodiode)
                    && sweep.traces[i].kind == TraceKind::Voltage =>
            {
                if !*warned {
                    *warned = true;
                    warnings.push(format!(
                        "{file}: {at}: trace {} {:?} is the amplifier's voltage \
                         monitor, not a {}: the series has no {} trace",
                        i + 1,
                        sweep.traces[i].label,
                        role.name(),
                        role.name()
                    ));
                }
                None
            }
            other => other,
        };
        if let Some(i) = index {
            let trace = &sweep.traces[i];
            let expected = spec.unit.as_deref().unwrap_or(role.default_unit());
            if trace.unit != expected {
                return Err(LayoutError::UnitMismatch(Box::new(UnitMismatch {
                    file,
                    at,
                    position: i + 1,
                    label: trace.label.clone(),
                    role: role.name(),
                    found: trace.unit.clone(),
                    expected: expected.to_string(),
                })));
            }
        }
        picks.push((role, index));
    }
    for (role, index) in picks {
        for (i, trace) in sweep.traces.iter_mut().enumerate() {
            if Some(i) == index {
                trace.kind = role.kind();
            } else if trace.kind == role.kind() {
                trace.kind = TraceKind::Other;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use super::*;
    use crate::sources::{AmplifierState, Group, Series, SourceFormat, Sweep, Trace};

    fn trace(label: &str, unit: &str, kind: TraceKind) -> Trace {
        Trace {
            label: label.into(),
            unit: unit.into(),
            kind,
            sample_interval_s: 1e-4,
            t0_s: 0.0,
            samples: vec![0.0; 4],
        }
    }

    fn recording(traces: Vec<Trace>) -> Recording {
        Recording {
            path: "rec.dat".into(),
            format: SourceFormat::Synthetic,
            groups: vec![Group {
                label: "cell".into(),
                series: vec![Series {
                    label: "steps".into(),
                    sweeps: vec![Sweep {
                        label: "sweep 1".into(),
                        start_s: 0.0,
                        traces,
                        rebuilt: vec![],
                        gaps: Vec::new(),
                    }],
                    amplifier: AmplifierState::default(),
                    metadata: BTreeMap::new(),
                }],
            }],
            metadata: BTreeMap::new(),
            warnings: vec![],
        }
    }

    fn kinds(rec: &Recording) -> Vec<TraceKind> {
        rec.groups[0].series[0].sweeps[0]
            .traces
            .iter()
            .map(|t| t.kind)
            .collect()
    }

    #[test]
    fn overrides_parse_positions_labels_units_and_none() {
        let l = parse_trace_overrides("current=1,command=stim:V, photodiode=none").unwrap();
        assert_eq!(l.current, Some(TraceSpec::at(1)));
        assert_eq!(l.command.as_ref().unwrap().label.as_deref(), Some("stim"));
        assert_eq!(l.command.as_ref().unwrap().unit.as_deref(), Some("V"));
        assert!(l.photodiode.as_ref().unwrap().none);
        assert_eq!(l.to_overrides(), "current=1,command=stim:V,photodiode=none");
        assert_eq!(parse_trace_overrides(&l.to_overrides()).unwrap(), l);
        for bad in [
            "current",
            "piezo=2",
            "current=0",
            "current=1,current=2",
            "command=",
        ] {
            assert!(parse_trace_overrides(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn positions_retag_the_lab_layout() {
        // The lab's layout with labels the guesser reads otherwise.
        let mut rec = recording(vec![
            trace("Imon", "A", TraceKind::Current),
            trace("Adc-1", "V", TraceKind::Other),
            trace("Adc-2", "V", TraceKind::Other),
        ]);
        let layout = parse_trace_overrides("current=1,command=2,photodiode=3").unwrap();
        apply_layout(&mut rec, &layout).unwrap();
        assert_eq!(
            kinds(&rec),
            vec![
                TraceKind::Current,
                TraceKind::Command,
                TraceKind::Photodiode
            ]
        );
        // An older file: the photodiode is trace 2, no command.
        let mut rec = recording(vec![
            trace("Imon", "A", TraceKind::Current),
            trace("stim", "V", TraceKind::Command),
        ]);
        let layout = parse_trace_overrides("photodiode=2,command=none").unwrap();
        apply_layout(&mut rec, &layout).unwrap();
        assert_eq!(kinds(&rec), vec![TraceKind::Current, TraceKind::Photodiode]);
    }

    #[test]
    fn a_unit_that_contradicts_the_role_is_refused_by_name() {
        let mut rec = recording(vec![
            trace("Imon", "A", TraceKind::Current),
            trace("Vmon", "V", TraceKind::Voltage),
        ]);
        let layout = parse_trace_overrides("current=2").unwrap();
        let e = apply_layout(&mut rec, &layout).unwrap_err().to_string();
        assert!(
            e.contains("cell 1 series 1 sweep 1: trace 2 \"Vmon\""),
            "{e}"
        );
        assert!(e.contains("unit is \"V\" where \"A\" was expected"), "{e}");
    }

    #[test]
    fn the_force_role_takes_a_trace_in_newtons_by_label_or_position() {
        let mut rec = recording(vec![
            trace("Imon", "A", TraceKind::Current),
            trace("stim", "V", TraceKind::Command),
            trace("Adc-2", "N", TraceKind::Other),
        ]);
        let layout = parse_trace_overrides("force=adc-2").unwrap();
        assert_eq!(layout.to_overrides(), "force=adc-2");
        apply_layout(&mut rec, &layout).unwrap();
        assert_eq!(
            kinds(&rec),
            vec![TraceKind::Current, TraceKind::Command, TraceKind::Force]
        );
        // A force role on a trace in volts is refused: N is the default unit of the role.
        let mut rec = recording(vec![
            trace("Imon", "A", TraceKind::Current),
            trace("Force", "V", TraceKind::Other),
        ]);
        let e = apply_layout(&mut rec, &parse_trace_overrides("force=2").unwrap())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("is the force by the rig profile") && e.contains("where \"N\""),
            "{e}"
        );
        // The profile's TOML names the role `force`.
        let l: TraceLayout = toml::from_str("force = { label = \"Force\" }").unwrap();
        assert_eq!(l.force.unwrap().label.as_deref(), Some("Force"));
    }

    #[test]
    fn the_amplifier_monitor_is_never_taken_for_the_command() {
        let mut rec = recording(vec![
            trace("I-mon", "A", TraceKind::Current),
            trace("V-mon", "V", TraceKind::Voltage),
        ]);
        let layout = parse_trace_overrides("current=1,command=2,photodiode=3").unwrap();
        apply_layout(&mut rec, &layout).unwrap();
        assert_eq!(kinds(&rec), vec![TraceKind::Current, TraceKind::Voltage]);
        assert!(rec.warnings[0].contains("voltage monitor, not a command"));
    }
}
