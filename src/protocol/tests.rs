//! Tests of protocol parsing and sampling against hand-computed waveforms, the shipped
//! protocols, and the malformed files of `tests/data/protocols/invalid/`.

use std::path::{Path, PathBuf};

use super::*;

fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

fn shipped(name: &str) -> Protocol {
    let path = repo("protocols").join(name);
    Protocol::from_file(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Command of a sampled sweep at time t (ms), by sample index.
fn at(s: &SampledSweep, t_ms: f64) -> f64 {
    s.command[(t_ms * 1e-3 * s.sample_rate_hz).round() as usize]
}

#[test]
fn every_shipped_protocol_parses() {
    let mut n = 0;
    for entry in std::fs::read_dir(repo("protocols")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let p = Protocol::from_file(&path).unwrap_or_else(|e| panic!("{e}"));
            assert!(!p.name.is_empty());
            assert_eq!(p.sweeps().len(), p.sweep_count());
            n += 1;
        }
    }
    assert!(n >= 7, "only {n} protocol files");
}

#[test]
fn step_family_plateaus_and_increments() {
    let p = shipped("steps_1_to_10um.toml");
    assert_eq!(p.clamp, Clamp::Displacement);
    assert_eq!(p.sample_rate_hz, 10_000.0);
    let sweeps = p.sweeps();
    assert_eq!(sweeps.len(), 10);
    for (k, s) in sweeps.iter().enumerate() {
        let depth = (k + 1) as f64;
        assert_eq!(s.t0_ms, 1000.0 * k as f64);
        assert_eq!(s.command.len(), 6000);
        assert_eq!(at(s, 50.0), 0.0);
        assert_eq!(s.command[999], 0.0, "last baseline sample");
        assert_eq!(s.command[1000], depth, "first sample of the step at 100 ms");
        assert_eq!(at(s, 250.0), depth);
        assert_eq!(s.command[3999], depth);
        assert_eq!(s.command[4000], 0.0);
        assert_eq!(s.stimulus_edges_ms(), vec![100.0, 400.0]);
        assert_eq!(s.first_stimulus_ms(), Some(100.0));
    }
    assert_eq!(p.deepest(), 10.0);
    assert_eq!(p.duration_ms(), 9000.0 + 600.0);
}

#[test]
fn ramp_slopes_match_the_speeds() {
    let p = shipped("ramps_8um.toml");
    let speeds = [106.0, 320.0, 1000.0, 3790.0];
    for (s, speed) in p.sweeps().iter().zip(speeds) {
        let ramp_ms = 8.0 / speed * 1e3;
        assert!((s.duration_ms() - (100.0 + 2.0 * ramp_ms + 300.0 + 100.0)).abs() < 1e-9);
        // Slope between two samples inside the ramp in, µm/s.
        let i1 = 1001;
        let i2 = 1000 + (ramp_ms * 10.0) as usize - 1;
        let slope = (s.command[i2] - s.command[i1]) / ((i2 - i1) as f64 * 1e-4);
        assert!((slope - speed).abs() < 1e-9 * speed, "{slope} vs {speed}");
        // Plateau at 8 µm, ramp out at the same speed, back to 0.
        assert_eq!(at(s, 100.0 + ramp_ms + 150.0), 8.0);
        let j1 = ((100.0 + ramp_ms + 300.0) * 10.0).ceil() as usize + 1;
        let slope_out = (s.command[j1 + 1] - s.command[j1]) / 1e-4;
        assert!((slope_out + speed).abs() < 1e-9 * speed, "{slope_out}");
        assert_eq!(*s.command.last().unwrap(), 0.0);
        assert_eq!(s.deepest(), 8.0);
    }
}

#[test]
fn sines_have_the_right_period_amplitude_and_offset() {
    let p = shipped("sines_5um_offset.toml");
    for (s, f) in p.sweeps().iter().zip([10.0, 100.0, 500.0]) {
        let start = 4000; // 400 ms
        let end = 9000; // 900 ms
        let part = &s.command[start..end];
        let max = part.iter().copied().fold(f64::MIN, f64::max);
        let min = part.iter().copied().fold(f64::MAX, f64::min);
        assert!(
            (max - 6.0).abs() < 1e-9 && (min - 4.0).abs() < 1e-9,
            "{f} Hz: {min}..{max}"
        );
        // Upward crossings of the 5 µm offset, interpolated: spacing = one period.
        let mut ups = Vec::new();
        for i in 1..part.len() {
            let (a, b) = (part[i - 1] - 5.0, part[i] - 5.0);
            if a < 0.0 && b >= 0.0 {
                ups.push((i as f64 - 1.0 + a / (a - b)) * 1e-4);
            }
        }
        let periods = ups.len() - 1;
        let period = (ups[periods] - ups[0]) / periods as f64;
        assert!(
            (period - 1.0 / f).abs() < 1e-6 / f,
            "{f} Hz: period {period}"
        );
        assert_eq!(ups.len() as f64, 0.5 * f - 1.0, "{f} Hz: crossings");
        assert_eq!(at(s, 950.0), 5.0, "back at the offset after the sine");
        assert_eq!(at(s, 1100.0), 0.0);
    }
}

#[test]
fn pre_indentation_family_and_its_match() {
    let pre = shipped("pre_indent_steps.toml").sweeps();
    let no = shipped("no_pre_indent_steps.toml").sweeps();
    assert_eq!(pre.len(), no.len());
    for (k, (a, b)) in pre.iter().zip(&no).enumerate() {
        let delta = (k + 1) as f64;
        assert_eq!(at(a, 400.0), 5.0, "pre-indentation");
        assert_eq!(at(a, 750.0), 5.0 + delta);
        assert_eq!(at(a, 1000.0), 5.0);
        assert_eq!(at(a, 1300.0), 0.0);
        assert_eq!(at(b, 400.0), 0.0);
        assert_eq!(at(b, 750.0), delta);
        assert_eq!(at(b, 1000.0), 0.0);
        // Same relative step at the same time, same sweep length.
        assert_eq!(a.duration_ms(), b.duration_ms());
        let on_a = a.segments[2].start_ms;
        let on_b = b.segments[1].start_ms;
        assert_eq!(on_a, on_b);
        assert_eq!(
            a.segments[2].to - a.segments[2].from,
            b.segments[1].to - b.segments[1].from
        );
        assert_eq!(
            a.segments[3].to - a.segments[3].from,
            b.segments[2].to - b.segments[2].from
        );
    }
}

#[test]
fn force_clamp_families_are_in_micronewtons() {
    let p = shipped("force_steps.toml");
    assert_eq!(p.clamp, Clamp::Force);
    assert_eq!(p.clamp.unit(), "µN");
    for (k, s) in p.sweeps().iter().enumerate() {
        assert_eq!(s.clamp, Clamp::Force);
        assert_eq!(at(s, 250.0), (k + 1) as f64);
    }
    let soft = shipped("force_steps_soft.toml");
    let last = soft.sweep(9).unwrap();
    assert!((at(&last, 250.0) - 1.0).abs() < 1e-12);
    assert!(soft.sweep(10).is_none());
}

#[test]
fn motion_is_the_filtered_command() {
    let p = shipped("steps_1_to_10um.toml");
    let s = p.sweep(4).unwrap();
    let motion = s.motion(&RigSettings::default()).unwrap();
    assert_eq!(motion.len(), s.command.len());
    // At rest before the step, settled at the end of the plateau, lagging at the edge.
    assert_eq!(motion[999], 0.0);
    assert!((motion[3999] - 5.0).abs() < 1e-9);
    assert!(motion[1001] < 0.05 * 5.0, "{}", motion[1001]);
    // 2 samples (200 µs) after the edge an 8-pole 2.5 kHz Bessel is past 50 %.
    assert!(motion[1003] > 0.5 * 5.0, "{}", motion[1003]);
}

#[test]
fn design_example_parses_as_documented() {
    let p = Protocol::from_file(&repo("tests/data/protocols/valid/design_example.toml")).unwrap();
    assert_eq!(p.segments.len(), 4);
    assert_eq!(p.sweeps.count, 10);
    let s = p.sweep(9).unwrap();
    // Sweep 10: step to 14, ramp to 8 at 320 µm/s (18.75 ms), 10 cycles of 100 Hz about 8.
    assert_eq!(at(&s, 200.0), 14.0);
    assert!((s.duration_ms() - (50.0 + 300.0 + 6.0 / 320.0 * 1e3 + 100.0)).abs() < 1e-9);
    assert!((p.deepest() - 14.0).abs() < 1e-12);
    assert_eq!(s.segments[3].peak, 9.0);
}

#[test]
fn hold_without_depth_keeps_level_and_hold_with_depth_jumps() {
    let text = r#"
[[segment]]
kind = "step"
to_um = 3.0
duration_ms = 1.0
[[segment]]
kind = "hold"
duration_ms = 1.0
[[segment]]
kind = "hold"
depth_um = 7.0
duration_ms = 1.0
"#;
    let p = Protocol::from_toml_str(text, "inline").unwrap();
    let s = p.sweep(0).unwrap();
    assert_eq!(s.command.len(), 30);
    assert_eq!(s.command[15], 3.0);
    assert_eq!(s.command[25], 7.0);
    assert_eq!(s.stimulus_edges_ms(), vec![0.0, 2.0]);
}

#[test]
fn sine_cut_short_reports_the_extremes_it_reaches() {
    // A quarter cycle only: peak +A, trough = the base.
    let text = r#"
[[segment]]
kind = "step"
to_um = 5.0
duration_ms = 10.0
[[segment]]
kind = "sine"
amplitude_um = 2.0
frequency_hz = 100.0
cycles = 0.25
"#;
    let p = Protocol::from_toml_str(text, "inline").unwrap();
    let s = p.sweep(0).unwrap();
    assert_eq!(s.segments[1].peak, 7.0);
    assert_eq!(s.segments[1].trough, 5.0);
    // 5 ± 6 µm would go below contact, but only if the sine reached its trough.
    let deep = text.replace("amplitude_um = 2.0", "amplitude_um = 6.0");
    assert!(Protocol::from_toml_str(&deep, "inline").is_ok());
    let full = deep.replace("cycles = 0.25", "cycles = 1");
    assert!(Protocol::from_toml_str(&full, "inline").is_err());
}

#[test]
fn travel_comes_from_the_rig() {
    let text = "[[segment]]\nkind = \"step\"\nto_um = 15.0\nduration_ms = 5.0\n";
    assert!(Protocol::from_toml_str(text, "inline").is_ok());
    let rig = RigSettings {
        travel_um: 12.0,
        ..RigSettings::default()
    };
    let err = Protocol::from_toml_str_with_rig(text, "inline", &rig).unwrap_err();
    assert!(
        err.to_string().contains("beyond the stack's 12 µm travel"),
        "{err}"
    );
}

#[test]
fn huge_protocols_are_refused_before_allocating() {
    let text = "sample_rate_hz = 1000000\n[[segment]]\nkind = \"hold\"\nduration_ms = 1e9\n";
    let err = Protocol::from_toml_str(text, "inline").unwrap_err();
    assert!(matches!(err, ProtocolError::TooLarge { .. }), "{err}");
}

#[test]
fn missing_file_names_the_path() {
    let err = Protocol::from_file(Path::new("no/such/protocol.toml")).unwrap_err();
    assert!(
        err.to_string()
            .starts_with("no/such/protocol.toml: cannot read"),
        "{err}"
    );
}

/// Each file in `tests/data/protocols/invalid/` starts with `# expect: FRAGMENT`; the error
/// must name the file and contain the fragment (line, table, field, expectation), and no two
/// files may give the same message.
#[test]
fn each_malformed_protocol_gets_its_own_precise_message() {
    let dir = repo("tests/data/protocols/invalid");
    let mut seen = std::collections::BTreeMap::new();
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let text = std::fs::read_to_string(&path).unwrap();
        let expect = text
            .lines()
            .next()
            .and_then(|l| l.strip_prefix("# expect: "))
            .unwrap_or_else(|| panic!("{}: no `# expect:` line", path.display()));
        let err = match Protocol::from_file(&path) {
            Ok(_) => panic!("{}: accepted", path.display()),
            Err(e) => e.to_string(),
        };
        assert!(err.starts_with(&path.display().to_string()), "{err}");
        assert!(
            err.contains(expect),
            "{}:\n  got      {err}\n  expected …{expect}…",
            path.display()
        );
        let message = err.replace(&path.display().to_string(), "");
        if let Some(other) = seen.insert(message.clone(), path.clone()) {
            panic!(
                "{} and {} give the same message {message}",
                path.display(),
                other.display()
            );
        }
    }
    assert!(seen.len() >= 25, "{} cases", seen.len());
}

/// Every prefix and every one-line deletion of every shipped protocol either parses or is
/// refused with a message naming the origin — never a panic.
#[test]
fn mangled_shipped_protocols_never_panic() {
    for entry in std::fs::read_dir(repo("protocols")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let text = std::fs::read_to_string(&path).unwrap();
        let check = |t: &str| {
            if let Err(e) = Protocol::from_toml_str(t, "mangled") {
                assert!(e.to_string().starts_with("mangled: "), "{e}");
            }
        };
        for (i, _) in text.char_indices().step_by(7) {
            check(&text[..i]);
        }
        let lines: Vec<&str> = text.lines().collect();
        for skip in 0..lines.len() {
            let t: Vec<&str> = lines
                .iter()
                .enumerate()
                .filter(|(i, _)| *i != skip)
                .map(|(_, l)| *l)
                .collect();
            check(&t.join("\n"));
        }
    }
}
