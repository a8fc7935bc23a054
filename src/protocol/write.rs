//! [`Protocol`] → TOML text that [`Protocol::from_toml_str`] reads back to the same
//! protocol: the keys of `docs/protocols.md`, in the clamp's unit, one `[[segment]]`
//! table per segment and the sweep family's `[sweeps]` table when there is more than
//! one sweep or a variation.

use std::fmt::Write as _;

use super::{Protocol, RampPace, Segment, SineExtent, VaryChange};

/// A float as TOML: Rust's shortest round-trip form (`40.0`, `1.6`, `1e-7`), which TOML
/// reads as the same double.
fn num(v: f64) -> String {
    if v.is_nan() {
        "nan".into()
    } else if v.is_infinite() {
        if v > 0.0 { "inf".into() } else { "-inf".into() }
    } else {
        format!("{v:?}")
    }
}

/// A TOML basic string with its escapes.
fn string(s: &str) -> String {
    toml::Value::String(s.to_string()).to_string()
}

impl Protocol {
    /// True when `other` plays the same stimulus under the same name: the same name,
    /// rate, clamp, segments and sweep family (where each came from in its file, and the
    /// file itself, aside).
    pub fn same_values(&self, other: &Protocol) -> bool {
        let (a, b) = (&self.sweeps, &other.sweeps);
        self.name == other.name
            && self.sample_rate_hz == other.sample_rate_hz
            && self.clamp == other.clamp
            && self.segments == other.segments
            && a.count == b.count
            && a.interval_ms == b.interval_ms
            && a.vary.len() == b.vary.len()
            && a.vary
                .iter()
                .zip(&b.vary)
                .all(|(x, y)| x.segment == y.segment && x.field == y.field && x.change == y.change)
    }

    /// The protocol as a TOML protocol file. `header` lines, when given, go first as
    /// `#` comments (e.g. where it was saved from).
    pub fn to_toml_string(&self, header: &[&str]) -> String {
        let mut out = String::new();
        for line in header {
            let _ = writeln!(out, "# {line}");
        }
        let s = self.clamp.suffix();
        let _ = writeln!(out, "name = {}", string(&self.name));
        let _ = writeln!(out, "sample_rate_hz = {}", num(self.sample_rate_hz));
        let _ = writeln!(out, "clamp = {}", string(self.clamp.name()));
        for seg in &self.segments {
            out.push_str("\n[[segment]]\n");
            let _ = writeln!(out, "kind = {}", string(seg.kind_name()));
            match seg {
                Segment::Hold { level, duration_ms } => {
                    if let Some(l) = level {
                        let _ = writeln!(out, "depth_{s} = {}", num(*l));
                    }
                    let _ = writeln!(out, "duration_ms = {}", num(*duration_ms));
                }
                Segment::Step { to, duration_ms } => {
                    let _ = writeln!(out, "to_{s} = {}", num(*to));
                    let _ = writeln!(out, "duration_ms = {}", num(*duration_ms));
                }
                Segment::Ramp { to, pace } => {
                    let _ = writeln!(out, "to_{s} = {}", num(*to));
                    let _ = match pace {
                        RampPace::Speed(v) => writeln!(out, "speed_{s}_per_s = {}", num(*v)),
                        RampPace::DurationMs(v) => writeln!(out, "duration_ms = {}", num(*v)),
                    };
                }
                Segment::Sine {
                    amplitude,
                    frequency_hz,
                    extent,
                } => {
                    let _ = writeln!(out, "amplitude_{s} = {}", num(*amplitude));
                    let _ = writeln!(out, "frequency_hz = {}", num(*frequency_hz));
                    let _ = match extent {
                        SineExtent::Cycles(c) => writeln!(out, "cycles = {}", num(*c)),
                        SineExtent::DurationMs(v) => writeln!(out, "duration_ms = {}", num(*v)),
                    };
                }
            }
        }
        let family = &self.sweeps;
        if family.count > 1 || !family.vary.is_empty() {
            out.push_str("\n[sweeps]\n");
            let _ = writeln!(out, "count = {}", family.count);
            let _ = writeln!(out, "interval_ms = {}", num(family.interval_ms));
            if !family.vary.is_empty() {
                let items: Vec<String> = family
                    .vary
                    .iter()
                    .map(|v| {
                        let change = match &v.change {
                            VaryChange::Step(d) => format!("step = {}", num(*d)),
                            VaryChange::Values(vs) => format!(
                                "values = [{}]",
                                vs.iter().map(|x| num(*x)).collect::<Vec<_>>().join(", ")
                            ),
                        };
                        format!(
                            "{{ segment = {}, field = {}, {change} }}",
                            v.segment,
                            string(&v.field)
                        )
                    })
                    .collect();
                let _ = writeln!(out, "vary = [{}]", items.join(", "));
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::super::{Clamp, Protocol, RampPace, Segment, SineExtent, VaryChange};

    /// Every shipped protocol, written and read back, is the protocol its file gives.
    #[test]
    fn shipped_protocols_read_back_the_same() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("protocols");
        let mut n = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_none_or(|e| e != "toml") {
                continue;
            }
            let p = Protocol::from_file(&path).unwrap();
            let text = p.to_toml_string(&["round trip"]);
            let back = Protocol::from_toml_str(&text, "<written>")
                .unwrap_or_else(|e| panic!("{}: {e}\n{text}", path.display()));
            assert!(back.same_values(&p), "{}\n{text}", path.display());
            // Field by field too, so that `same_values` is not the only judge.
            assert_eq!(back.segments, p.segments);
            assert_eq!(back.sweeps.count, p.sweeps.count);
            assert_eq!(back.sweeps.interval_ms, p.sweeps.interval_ms);
            for (x, y) in back.sweeps.vary.iter().zip(&p.sweeps.vary) {
                assert_eq!(
                    (x.segment, &x.field, &x.change),
                    (y.segment, &y.field, &y.change)
                );
            }
            assert_eq!(back.sweeps.vary.len(), p.sweeps.vary.len());
            assert_eq!(back.sweeps(), p.sweeps(), "{}", path.display());
            n += 1;
        }
        assert!(n >= 3, "{n} protocols");
    }

    /// Values set in code (as the preview's edits set them) come back from the file.
    #[test]
    fn edited_values_come_back() {
        let text = r#"
name = "edit me"
[[segment]]
kind = "hold"
depth_um = 1.0
duration_ms = 50.0
[[segment]]
kind = "step"
to_um = 2.0
duration_ms = 100.0
[[segment]]
kind = "ramp"
to_um = 3.0
speed_um_per_s = 320.0
[[segment]]
kind = "sine"
amplitude_um = 0.5
frequency_hz = 100.0
cycles = 10
[sweeps]
count = 3
interval_ms = 1000.0
vary = [{ segment = 2, field = "to_um", step = 1.5 }, { segment = 3, field = "speed_um_per_s", values = [100, 200, 400] }]
"#;
        let mut p = Protocol::from_toml_str(text, "edit.toml").unwrap();
        p.name = "edited \"steps\"".into();
        p.segments[1] = Segment::Step {
            to: 4.5,
            duration_ms: 312.5,
        };
        p.segments[2] = Segment::Ramp {
            to: 7.25,
            pace: RampPace::Speed(640.0),
        };
        p.segments[3] = Segment::Sine {
            amplitude: 1.5,
            frequency_hz: 12.5,
            extent: SineExtent::DurationMs(80.0),
        };
        let back = Protocol::from_toml_str(&p.to_toml_string(&[]), "<written>").unwrap();
        assert_eq!(back.name, "edited \"steps\"");
        assert_eq!(back.clamp, Clamp::Displacement);
        assert_eq!(back.sample_rate_hz, 10_000.0);
        assert_eq!(
            back.segments[0],
            Segment::Hold {
                level: Some(1.0),
                duration_ms: 50.0
            }
        );
        assert_eq!(
            back.segments[1],
            Segment::Step {
                to: 4.5,
                duration_ms: 312.5
            }
        );
        assert_eq!(
            back.segments[2],
            Segment::Ramp {
                to: 7.25,
                pace: RampPace::Speed(640.0)
            }
        );
        assert_eq!(
            back.segments[3],
            Segment::Sine {
                amplitude: 1.5,
                frequency_hz: 12.5,
                extent: SineExtent::DurationMs(80.0)
            }
        );
        assert_eq!(back.sweeps.count, 3);
        assert_eq!(back.sweeps.interval_ms, 1000.0);
        assert_eq!(back.sweeps.vary[0].change, VaryChange::Step(1.5));
        assert_eq!(back.sweeps.vary[0].field, "to_um");
        assert_eq!(
            back.sweeps.vary[1].change,
            VaryChange::Values(vec![100.0, 200.0, 400.0])
        );
    }

    /// A force-clamp protocol keeps its µN keys.
    #[test]
    fn force_clamp_keys_are_in_micronewtons() {
        let text = "clamp = \"force\"\nsample_rate_hz = 5000\n[[segment]]\nkind = \"step\"\nto_un = 2.5\nduration_ms = 100\n";
        let p = Protocol::from_toml_str(text, "f.toml").unwrap();
        let out = p.to_toml_string(&[]);
        assert!(out.contains("to_un = 2.5"), "{out}");
        let back = Protocol::from_toml_str(&out, "<written>").unwrap();
        assert_eq!(back.clamp, Clamp::Force);
        assert_eq!(back.sample_rate_hz, 5000.0);
        assert_eq!(
            back.segments[0],
            Segment::Step {
                to: 2.5,
                duration_ms: 100.0
            }
        );
    }
}
