//! Prints what the Patchmaster reader makes of a bundle (a debugging aid).

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

fn main() {
    let path = std::env::args().nth(1).expect("usage: heka_dump FILE.dat");
    let rec = wormtouch::sources::heka::open(std::path::Path::new(&path), &Default::default())
        .unwrap_or_else(|e| panic!("{e}"));
    println!("{:?}", rec.metadata);
    for w in &rec.warnings {
        println!("warning: {w}");
    }
    for g in &rec.groups {
        println!("group {}", g.label);
        for s in &g.series {
            println!(
                "  series {} sweeps={} {:?} {:?}",
                s.label,
                s.sweeps.len(),
                s.amplifier,
                s.metadata
            );
            for w in s.sweeps.iter().take(2) {
                println!(
                    "    {} start={} cmd={:?}",
                    w.label,
                    w.start_s,
                    w.rebuilt
                        .iter()
                        .map(|o| (
                            o.dac_channel,
                            o.unit.as_str(),
                            o.amplifier_command,
                            o.samples.len()
                        ))
                        .collect::<Vec<_>>()
                );
                for t in &w.traces {
                    println!(
                        "      {} {} {:?} dt={} n={} first={:?}",
                        t.label,
                        t.unit,
                        t.kind,
                        t.sample_interval_s,
                        t.samples.len(),
                        &t.samples[..3.min(t.samples.len())]
                    );
                }
            }
        }
    }
}
