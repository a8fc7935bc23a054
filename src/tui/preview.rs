//! The preview source: a protocol's sweeps before anything is run, with segment editing.
//!
//! Each sweep shows the ideal command and the stage's motion (the command through the
//! rig's Bessel filter), which drives the model. Editing a segment (amplitude, duration,
//! speed, frequency, cycles) changes the protocol in memory, the current sweep is
//! resampled and the prediction follows through the model worker like any scene edit.

use std::sync::Arc;

use super::app::{SweepSource, ViewKind};
use super::data::{SweepData, TraceData};
use super::keymap::Action;
use crate::protocol::{Clamp, Protocol, RampPace, Segment, SineExtent};
use crate::rig::RigSettings;

/// An editable field of a segment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum SegField {
    Level,
    Duration,
    Speed,
    Frequency,
    Cycles,
}

impl SegField {
    fn name(self, clamp: Clamp) -> String {
        match self {
            SegField::Level => format!("level ({})", clamp.unit()),
            SegField::Duration => "duration (ms)".into(),
            SegField::Speed => format!("speed ({}/s)", clamp.unit()),
            SegField::Frequency => "frequency (Hz)".into(),
            SegField::Cycles => "cycles".into(),
        }
    }
}

fn fields(seg: &Segment) -> Vec<SegField> {
    match seg {
        Segment::Hold { level, .. } => {
            let mut v = Vec::new();
            if level.is_some() {
                v.push(SegField::Level);
            }
            v.push(SegField::Duration);
            v
        }
        Segment::Step { .. } => vec![SegField::Level, SegField::Duration],
        Segment::Ramp { pace, .. } => vec![
            SegField::Level,
            match pace {
                RampPace::Speed(_) => SegField::Speed,
                RampPace::DurationMs(_) => SegField::Duration,
            },
        ],
        Segment::Sine { extent, .. } => vec![
            SegField::Level,
            SegField::Frequency,
            match extent {
                SineExtent::Cycles(_) => SegField::Cycles,
                SineExtent::DurationMs(_) => SegField::Duration,
            },
        ],
    }
}

fn field_mut(seg: &mut Segment, f: SegField) -> Option<&mut f64> {
    match (seg, f) {
        (Segment::Hold { level, .. }, SegField::Level) => level.as_mut(),
        (
            Segment::Hold { duration_ms, .. } | Segment::Step { duration_ms, .. },
            SegField::Duration,
        ) => Some(duration_ms),
        (Segment::Step { to, .. } | Segment::Ramp { to, .. }, SegField::Level) => Some(to),
        (
            Segment::Ramp {
                pace: RampPace::Speed(s),
                ..
            },
            SegField::Speed,
        ) => Some(s),
        (
            Segment::Ramp {
                pace: RampPace::DurationMs(d),
                ..
            },
            SegField::Duration,
        ) => Some(d),
        (Segment::Sine { amplitude, .. }, SegField::Level) => Some(amplitude),
        (Segment::Sine { frequency_hz, .. }, SegField::Frequency) => Some(frequency_hz),
        (
            Segment::Sine {
                extent: SineExtent::Cycles(c),
                ..
            },
            SegField::Cycles,
        ) => Some(c),
        (
            Segment::Sine {
                extent: SineExtent::DurationMs(d),
                ..
            },
            SegField::Duration,
        ) => Some(d),
        _ => None,
    }
}

/// A protocol as the preview view walks and edits it.
pub struct ProtocolSource {
    protocol: Protocol,
    rig: RigSettings,
    /// Selected segment, index into `protocol.segments`.
    segment: usize,
    /// Selected field of that segment.
    field: usize,
    /// Edits made so far.
    edits: usize,
    /// The protocol as last saved (or opened): edits since are unsaved.
    saved: Protocol,
    /// Why the last edit was refused (it would make the protocol invalid).
    refused: Option<String>,
}

impl ProtocolSource {
    /// A source over `protocol` on rig `rig`.
    pub fn new(protocol: Protocol, rig: RigSettings) -> Self {
        ProtocolSource {
            saved: protocol.clone(),
            protocol,
            rig,
            segment: 0,
            field: 0,
            edits: 0,
            refused: None,
        }
    }

    /// Whether the protocol as edited reads back from its file form (every sweep of the
    /// family within the rig's travel, durations positive, …); the refusal otherwise.
    fn check(&self) -> Result<(), String> {
        let text = self.protocol.to_toml_string(&[]);
        Protocol::from_toml_str_with_rig(&text, &self.protocol.origin, &self.rig)
            .map(|_| ())
            .map_err(|e| e.to_string())
    }

    fn step_field(&mut self, up: bool) -> bool {
        let clamp = self.protocol.clamp;
        let travel = self.rig.travel_um;
        let Some(seg) = self.protocol.segments.get_mut(self.segment) else {
            return false;
        };
        let fs = fields(seg);
        let Some(&f) = fs.get(self.field.min(fs.len().saturating_sub(1))) else {
            return false;
        };
        let is_sine = matches!(seg, Segment::Sine { .. });
        let Some(v) = field_mut(seg, f) else {
            return false;
        };
        let old = *v;
        let mul = |v: f64, k: f64, lo: f64, hi: f64| (if up { v * k } else { v / k }).clamp(lo, hi);
        *v = match f {
            SegField::Level => {
                let hi = match clamp {
                    Clamp::Displacement if is_sine => travel / 2.0,
                    Clamp::Displacement => travel,
                    Clamp::Force => 1000.0,
                };
                (old + if up { 0.5 } else { -0.5 }).clamp(0.0, hi)
            }
            SegField::Duration => mul(old, 1.25, 0.1, 5000.0),
            SegField::Speed => mul(old, 2.0, 1.0, 1e5),
            SegField::Frequency => mul(old, 2.0, 0.1, 5000.0),
            SegField::Cycles => (old + if up { 1.0 } else { -1.0 }).clamp(0.5, 1000.0),
        };
        if *v == old {
            return false;
        }
        // An edit that would make the protocol unreadable (a varied step beyond the
        // stack's travel in a later sweep, say) is undone and said.
        if let Err(e) = self.check() {
            if let Some(v) = self
                .protocol
                .segments
                .get_mut(self.segment)
                .and_then(|seg| field_mut(seg, f))
            {
                *v = old;
            }
            self.refused = Some(e);
            return false;
        }
        self.edits += 1;
        true
    }
}

impl SweepSource for ProtocolSource {
    fn kind(&self) -> ViewKind {
        ViewKind::Preview
    }

    fn name(&self) -> String {
        self.protocol.name.clone()
    }

    fn series_count(&self) -> usize {
        1
    }

    fn series_label(&self, _series: usize) -> String {
        format!("{} clamp", self.protocol.clamp.name())
    }

    fn sweep_count(&self, _series: usize) -> usize {
        self.protocol.sweep_count()
    }

    fn load(&mut self, _series: usize, sweep: usize) -> SweepData {
        let Some(s) = self.protocol.sweep(sweep) else {
            return SweepData {
                note: Some("the protocol has no such sweep".into()),
                ..Default::default()
            };
        };
        let dt = 1.0 / s.sample_rate_hz;
        let unit = s.clamp.unit();
        let (motion, note) = match s.motion(&self.rig) {
            Ok(m) => (Some(m), None),
            Err(e) => (None, Some(format!("command filter: {e}"))),
        };
        let drive = motion.clone().unwrap_or_else(|| s.command.clone());
        SweepData {
            label: format!("{:.0} ms", s.duration_ms()),
            command_um: Some(TraceData::new(
                format!("command ({unit})"),
                dt,
                0.0,
                s.command.clone(),
            )),
            photodiode_um: motion
                .map(|m| TraceData::new(format!("stage motion ({unit})"), dt, 0.0, m)),
            current_pa: None,
            drive_um: Some((Arc::new(drive), s.sample_rate_hz)),
            force_clamp: s.clamp == Clamp::Force,
            recorded_peaks: Vec::new(),
            qc: None,
            note,
            ..Default::default()
        }
    }

    fn protocol(&self) -> Option<(&Protocol, &RigSettings)> {
        Some((&self.protocol, &self.rig))
    }

    fn protocol_unsaved(&self) -> bool {
        !self.protocol.same_values(&self.saved)
    }

    fn protocol_saved(&mut self) {
        self.saved = self.protocol.clone();
    }

    fn edit(&mut self, action: Action) -> bool {
        self.refused = None;
        let n = self.protocol.segments.len();
        if n == 0 {
            return false;
        }
        match action {
            Action::NextSegment => {
                self.segment = (self.segment + 1) % n;
                self.field = 0;
                false
            }
            Action::PrevSegment => {
                self.segment = (self.segment + n - 1) % n;
                self.field = 0;
                false
            }
            Action::NextSegmentField => {
                let k = fields(&self.protocol.segments[self.segment]).len().max(1);
                self.field = (self.field + 1) % k;
                false
            }
            Action::SegmentUp => self.step_field(true),
            Action::SegmentDown => self.step_field(false),
            _ => false,
        }
    }

    fn edit_status(&self) -> Option<String> {
        let clamp = self.protocol.clamp;
        let mut seg = self.protocol.segments.get(self.segment)?.clone();
        let fs = fields(&seg);
        let parts: Vec<String> = fs
            .iter()
            .enumerate()
            .map(|(i, f)| {
                let v = field_mut(&mut seg, *f)
                    .map(|v| format!("{v:.4}"))
                    .unwrap_or_default();
                let v = v.trim_end_matches('0').trim_end_matches('.').to_string();
                if i == self.field {
                    format!("▸{} {v}◂", f.name(clamp))
                } else {
                    format!("{} {v}", f.name(clamp))
                }
            })
            .collect();
        let state = match (&self.refused, self.edits) {
            (Some(why), _) => format!(" · refused: {why}"),
            (None, 0) => String::new(),
            (None, n) if !self.protocol.same_values(&self.saved) => {
                format!(" · {n} edits (unsaved, W saves)")
            }
            (None, n) => format!(" · {n} edits"),
        };
        Some(format!(
            "segment {}/{} {}: {} │ s/S segment · f field · ↑↓ change{state}",
            self.segment + 1,
            self.protocol.segments.len(),
            seg.kind_name(),
            parts.join(" · "),
        ))
    }
}
