//! One module per subcommand: its `clap` arguments and its `run`.

pub mod bench;
pub mod calibrate;
pub mod convert;
pub mod demo;
pub mod device_sim;
pub mod figures;
pub mod inspect;
pub mod live;
pub mod mech;
pub mod predict;
pub mod preview;
pub mod protocol;
pub mod qc;
pub mod replay;
pub mod scene;

/// An error and its causes on one line: `outer: inner: innermost`.
pub fn one_line(err: &anyhow::Error) -> String {
    let mut parts: Vec<String> = Vec::new();
    for cause in err.chain() {
        let text = cause.to_string();
        if !parts.iter().any(|p| p.contains(&text)) {
            parts.push(text);
        }
    }
    parts.join(": ")
}

/// Writes `value` as pretty JSON on stdout, followed by a newline.
pub fn print_json<T: serde::Serialize>(value: &T) -> anyhow::Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    // As an io::Error, so a closed pipe is recognised (and treated as success) by main.
    serde_json::to_writer_pretty(&mut out, value).map_err(std::io::Error::from)?;
    writeln!(out)?;
    Ok(())
}
