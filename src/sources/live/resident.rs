//! The process's resident memory, for the live session's report (a long session must
//! stay flat): `VmRSS` of `/proc/self/status` (Linux; `None` elsewhere or unreadable).

/// Resident set size of this process now, MB (10^6 bytes).
pub fn resident_set_mb() -> Option<f64> {
    status_kb("VmRSS:").map(|kb| kb * 1e3 / 1e6)
}

/// Largest resident set size of this process so far (`VmHWM`), MB.
pub fn peak_resident_set_mb() -> Option<f64> {
    status_kb("VmHWM:").map(|kb| kb * 1e3 / 1e6)
}

fn status_kb(key: &str) -> Option<f64> {
    let text = std::fs::read_to_string("/proc/self/status").ok()?;
    parse_kb(&text, key)
}

/// The value in kB of line `key` (`VmRSS:   1234 kB`) of a `/proc/*/status` text.
pub fn parse_kb(status: &str, key: &str) -> Option<f64> {
    let line = status.lines().find(|l| l.starts_with(key))?;
    let mut words = line[key.len()..].split_whitespace();
    let value: f64 = words.next()?.parse().ok()?;
    (words.next() == Some("kB")).then_some(value)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_a_status_line_and_reads_its_own() {
        let text = "Name:\twormtouch\nVmHWM:\t  20480 kB\nVmRSS:\t   10240 kB\n";
        assert_eq!(parse_kb(text, "VmRSS:"), Some(10240.0));
        assert_eq!(parse_kb(text, "VmHWM:"), Some(20480.0));
        assert_eq!(parse_kb(text, "VmSwap:"), None);
        assert_eq!(parse_kb("VmRSS: lots kB", "VmRSS:"), None);
        assert_eq!(parse_kb("VmRSS: 12 pages", "VmRSS:"), None);
        // This process: more than a megabyte, and the peak at least as large.
        if let (Some(now), Some(peak)) = (resident_set_mb(), peak_resident_set_mb()) {
            assert!(now > 1.0 && peak >= now * 0.999, "{now} {peak}");
        }
    }
}
