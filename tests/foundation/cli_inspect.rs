//! `wormtouch inspect` text on the real Patchmaster bundles: amplifier numbers to at most
//! 4 significant digits (the JSON keeps every digit), one spelling of the units, correct
//! plurals, and the amplifier channels of a multipatch bundle printed once.

use super::{heka_sample, stderr, stdout, wormtouch};

/// Significant digits of a number as printed: leading zeros never count, trailing zeros
/// of a whole number do not either ("1594000000" has 4).
fn significant_digits(number: &str) -> usize {
    let digits: String = number.chars().filter(|c| c.is_ascii_digit()).collect();
    let digits = digits.trim_start_matches('0');
    if number.contains('.') {
        digits.len()
    } else {
        digits.trim_end_matches('0').len()
    }
}

/// Every number printed before an amplifier unit (`7.305 MΩ,` → "7.305").
fn amplifier_numbers(text: &str) -> Vec<(String, String)> {
    let words: Vec<&str> = text.split_whitespace().collect();
    words
        .windows(2)
        .filter_map(|w| {
            let unit = w[1].trim_end_matches([',', ':', ')']);
            ["MΩ", "pF", "pA", "mV"]
                .contains(&unit)
                .then(|| (w[0].to_string(), unit.to_string()))
        })
        .filter(|(n, _)| n.parse::<f64>().is_ok())
        .collect()
}

fn inspect(name: &str) -> String {
    let path = heka_sample(name);
    let o = wormtouch(&["inspect", &path]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    stdout(&o)
}

fn json(name: &str) -> serde_json::Value {
    let o = wormtouch(&["inspect", &heka_sample(name), "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    serde_json::from_str(&stdout(&o)).unwrap()
}

#[test]
fn amplifier_values_have_at_most_four_significant_digits() {
    for name in [
        "load-heka-python__1.dat",
        "patchview__190604s1c7r1.dat",
        "patchview__test_singleFP.dat",
    ] {
        let text = inspect(name);
        let numbers = amplifier_numbers(&text);
        assert!(numbers.len() >= 3, "{name}: {numbers:?}\n{text}");
        for (n, unit) in &numbers {
            assert!(
                significant_digits(n) <= 4,
                "{name}: {n} {unit} has more than 4 significant digits\n{text}"
            );
        }
        assert!(!text.contains("MOhm"), "{name}: one spelling, MΩ\n{text}");
        for plural in [" 1 groups", " 1 sweeps", " 1 traces", " 1 samples"] {
            assert!(!text.contains(plural), "{name}: {plural:?}\n{text}");
        }
        // Each series line's Rs is the JSON's full-precision value rounded to 4 digits.
        let doc = json(name);
        for group in doc["groups"].as_array().unwrap() {
            for series in group["series"].as_array().unwrap() {
                let rs = series["series_resistance_mohm"].as_f64().unwrap();
                let decimals = (3 - rs.log10().floor() as i32).max(0) as usize;
                let shown = format!("{rs:.decimals$}");
                let shown = shown.trim_end_matches('0').trim_end_matches('.');
                assert!(
                    text.contains(&format!(": Rs {shown} MΩ, C-slow ")),
                    "{name}: Rs {rs} not shown as {shown}\n{text}"
                );
            }
        }
    }
}

#[test]
fn rates_units_and_plurals_read_as_a_person_writes_them() {
    // Rs = 1/G-series = 7.3049 MΩ (the value the qc test checks), 20 kHz sampling.
    let vc = inspect("load-heka-python__1.dat");
    assert!(
        vc.starts_with(
            "tests/data/heka/load-heka-python__1.dat: Patchmaster, 1 group, 4 series, 34 sweeps\n"
        ),
        "{vc}"
    );
    assert!(
        vc.contains("  series 1 \"fast-app 11sweep\": Rs 7.305 MΩ, C-slow 12.32 pF, holding 0 mV, 11 sweeps\n"),
        "{vc}"
    );
    assert!(
        vc.contains("      I-mon [current, A] 20 kHz, 7900 samples\n"),
        "{vc}"
    );
    // The current-clamp bundle samples at 1/40 µs: printed as 25 kHz, one trace per sweep.
    let cc = inspect("patchview__test_singleFP.dat");
    assert!(
        cc.contains(": Patchmaster, 1 group, 1 series, 50 sweeps\n"),
        "{cc}"
    );
    assert!(
        cc.contains("Vmon-1 [voltage, V] 25 kHz, 25000 samples"),
        "{cc}"
    );
    assert!(cc.contains(": 1 trace, samples 25000\n"), "{cc}");
    let doc = json("patchview__test_singleFP.dat");
    let rate = doc["groups"][0]["series"][0]["sweeps"][0]["traces"][0]["sample_rate_hz"]
        .as_f64()
        .unwrap();
    assert!(
        (rate - 25_000.0).abs() < 1e-6 && rate != 25_000.0,
        "JSON keeps {rate}"
    );
}

#[test]
fn multipatch_amplifier_channels_are_printed_once() {
    // 190604s1c7r1: 8 amplifiers, the same numbers in series 1–3; in series 4 amplifier 6
    // holds 9.688 pA instead of 29.69 pA.
    let text = inspect("patchview__190604s1c7r1.dat");
    assert_eq!(
        text.matches("      Vmon-1: Rs 56.67 MΩ, C-slow 13.58 pF, holding current 15 pA\n")
            .count(),
        1,
        "{text}"
    );
    assert_eq!(
        text.matches("amplifier channels as in series 1\n").count(),
        2,
        "{text}"
    );
    assert!(
        text.contains(
            "    amplifier channels (only those that differ from series 1):\n      Vmon-6: Rs 70.23 MΩ, C-slow 163.3 pF, holding current 9.688 pA\n    sweep 1"
        ),
        "{text}"
    );
    assert!(!text.contains("trace.Vmon"), "{text}");
    let doc = json("patchview__190604s1c7r1.dat");
    assert_eq!(
        doc["groups"][0]["series"][3]["metadata"]["trace.Vmon-6.holding_current_pa"],
        "9.687688013352595",
        "the JSON keeps every digit"
    );
}
