//! What `wormtouch measure` writes: the per-sweep CSV, the per-cell plots and the text
//! summary (the JSON is `Output` serialized).

use super::*;

pub(super) fn csv_opt(v: Option<f64>) -> String {
    v.map_or(String::new(), |x| format!("{x}"))
}

pub(super) fn csv_text(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

pub(super) fn write_csv(path: &Path, rows: &[Row]) -> std::io::Result<()> {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(
        f,
        "file,cell,series,protocol,sweep,stimulus,kind,start_ms,stop_ms,size_um,position_um,\
         velocity_um_per_s,detected,peak_pa,t_peak_ms,tau_act_ms,tau_decay_ms,t_half_ms,\
         charge_pc,predicted_peak_pa,predicted_charge_pc,qc_pass,qc_reasons"
    )?;
    for r in rows {
        let v = &r.recorded;
        writeln!(
            f,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            csv_text(&r.file),
            r.cell,
            r.series,
            csv_text(&r.protocol),
            r.sweep,
            r.stimulus,
            r.kind,
            r.start_ms,
            r.stop_ms,
            r.size_um,
            r.position_um,
            r.velocity_um_per_s,
            v.detected,
            v.peak_pa,
            csv_opt(v.t_peak_ms),
            csv_opt(v.tau_act_ms),
            csv_opt(v.tau_decay_ms),
            csv_opt(v.t_half_ms),
            v.charge_pc,
            csv_opt(r.predicted.as_ref().map(|p| p.peak_pa)),
            csv_opt(r.predicted.as_ref().map(|p| p.charge_pc)),
            r.qc_pass,
            csv_text(&r.qc_reasons.join("; ")),
        )?;
    }
    f.flush()
}

pub(super) fn write_plots(dir: &Path, out: &Output) -> anyhow::Result<()> {
    use wormtouch::figures::plot::render;
    use wormtouch::figures::{Mark, Panel, Series};
    std::fs::create_dir_all(dir)?;
    // Indenting stimuli (steps and sine onsets), by protocol and stimulus number.
    let mut curves: BTreeMap<(String, usize), Vec<&Pooled>> = BTreeMap::new();
    for p in out.pooled.iter().filter(|p| p.size_um > 0.0) {
        curves
            .entry((p.protocol.clone(), p.stimulus))
            .or_default()
            .push(p);
    }
    let panel = |title: &str, y_label: &str, f: &dyn Fn(&Pooled) -> (f64, Option<f64>)| {
        let mut series = Vec::new();
        for (k, ((protocol, stim), ps)) in curves.iter().enumerate() {
            let x: Vec<f64> = ps.iter().map(|p| p.size_um).collect();
            let y: Vec<f64> = ps.iter().map(|p| f(p).0).collect();
            series.push(Series::new(
                format!("{protocol} #{stim}"),
                x.clone(),
                y.clone(),
                Mark::Points,
                k + 1,
            ));
            // ± SEM as dashed bounds.
            let lo: Vec<f64> = ps.iter().map(|p| f(p).0 - f(p).1.unwrap_or(0.0)).collect();
            let hi: Vec<f64> = ps.iter().map(|p| f(p).0 + f(p).1.unwrap_or(0.0)).collect();
            series.push(Series::new("", x.clone(), lo, Mark::Dashed, k + 1));
            series.push(Series::new("", x, hi, Mark::Dashed, k + 1));
        }
        Panel {
            title: title.into(),
            x_label: "stimulus size (µm)".into(),
            y_label: y_label.into(),
            series,
            ..Panel::default()
        }
    };
    let current = panel(
        "current–depth (mean ± SEM across cells)",
        "|peak| (pA)",
        &|p| (p.peak_pa.mean.abs(), p.peak_pa.sem),
    );
    let charge = panel(
        "charge–depth (mean ± SEM across cells)",
        "|charge| (pC)",
        &|p| (p.charge_pc.mean.abs(), p.charge_pc.sem),
    );
    let mut by_protocol: BTreeMap<&str, Vec<&OnOff>> = BTreeMap::new();
    for o in &out.on_off {
        by_protocol.entry(o.protocol.as_str()).or_default().push(o);
    }
    let ratio = Panel {
        title: "off/on peak ratio (mean across cells)".into(),
        x_label: "on-step size (µm)".into(),
        y_label: "off / on".into(),
        series: by_protocol
            .iter()
            .enumerate()
            .map(|(k, (protocol, os))| {
                Series::new(
                    protocol.to_string(),
                    os.iter().map(|o| o.size_um).collect(),
                    os.iter().map(|o| o.ratio.mean).collect(),
                    Mark::Points,
                    k + 1,
                )
            })
            .collect(),
        ..Panel::default()
    };
    for (name, p) in [
        ("current_depth", current),
        ("charge_depth", charge),
        ("on_off_ratio", ratio),
    ] {
        render(&[p], 1, &dir.join(name))?;
    }
    Ok(())
}

pub(super) fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("—".to_string(), |x| format!("{x:.digits$}"))
}

pub(super) fn fmt_stat(s: &Stat, digits: usize) -> String {
    match s.sem {
        Some(e) => format!("{:.digits$} ± {e:.digits$}", s.mean),
        None => format!("{:.digits$}", s.mean),
    }
}

pub(super) fn print_text(out: &Output) -> std::io::Result<()> {
    let mut o = std::io::stdout().lock();
    writeln!(
        o,
        "{} of {} files measured, {} stimuli, {} sweeps excluded by sidecars, {} cells left out by --where",
        out.files_measured,
        out.files,
        out.rows.len(),
        out.excluded_sweeps,
        out.filtered_cells
    )?;
    let mut last: Option<(&str, usize)> = None;
    for c in &out.cells {
        if last != Some((c.file.as_str(), c.cell)) {
            writeln!(o, "{} cell {} ({})", c.file, c.cell, c.cell_label)?;
            writeln!(
                o,
                "  {:<12} {:>2} {:<11} {:>7} {:>7} {:>3} {:>9} {:>8} {:>7} {:>8} {:>7} {:>9}{}",
                "protocol",
                "#",
                "kind",
                "size µm",
                "pos µm",
                "n",
                "peak pA",
                "t_pk ms",
                "τ_act",
                "τ_decay",
                "t½ ms",
                "charge pC",
                if out.prediction.is_some() {
                    "  predicted pA"
                } else {
                    ""
                }
            )?;
            last = Some((c.file.as_str(), c.cell));
        }
        writeln!(
            o,
            "  {:<12} {:>2} {:<11} {:>7.2} {:>7.2} {:>3} {:>9.2} {:>8} {:>7} {:>8} {:>7} {:>9.4}{}",
            c.protocol,
            c.stimulus,
            c.kind,
            c.size_um,
            c.position_um,
            c.n,
            c.peak_pa,
            fmt_opt(c.t_peak_ms, 2),
            fmt_opt(c.tau_act_ms, 2),
            fmt_opt(c.tau_decay_ms, 2),
            fmt_opt(c.t_half_ms, 2),
            c.charge_pc,
            c.predicted_peak_pa
                .map_or(String::new(), |p| format!("  {p:>12.2}"))
        )?;
    }
    if !out.pooled.is_empty() {
        writeln!(o, "pooled across cells (mean ± SEM, n cells)")?;
        for p in &out.pooled {
            writeln!(
                o,
                "  {:<12} {:>2} {:<11} {:>7.2} µm at {:>6.2} µm: peak {} pA, charge {} pC (n {})",
                p.protocol,
                p.stimulus,
                p.kind,
                p.size_um,
                p.position_um,
                fmt_stat(&p.peak_pa, 2),
                fmt_stat(&p.charge_pc, 4),
                p.peak_pa.n
            )?;
        }
    }
    for r in &out.on_off {
        writeln!(
            o,
            "off/on {} {:.2} µm: {} (n {})",
            r.protocol,
            r.size_um,
            fmt_stat(&r.ratio, 3),
            r.ratio.n
        )?;
    }
    for n in &out.no_stimulus {
        writeln!(o, "no stimulus: {}", n.message)?;
    }
    for n in &out.errors {
        writeln!(o, "error: {}: {}", n.file, n.message)?;
    }
    Ok(())
}
