//! MODEL.md section 4 on the default scene.

use wormtouch::predict::PeakKind;

use super::*;

/// Half-decay time after a peak, ms: first sample where |I − I_base| < |peak|/2.
fn half_decay_ms(p: &Prediction, peak: &Peak) -> f64 {
    let i = (peak.t_ms * RATE / 1000.0).round() as usize;
    let k = p.current_mean_pa[i..]
        .iter()
        .position(|c| (c - peak.baseline_pa).abs() < 0.5 * peak.current_pa.abs())
        .expect("current decays");
    k as f64 * 1000.0 / RATE
}

#[test]
fn step_gives_symmetric_rapidly_adapting_on_and_off_currents() {
    // Fig 3A: on and off currents of similar size (off within 30 % of on), adapting
    // within tens of ms; tens of pA for 10 µm.
    let (s, lib) = (scene(), library());
    let w = stimulus(&[(0.0, 50.0, None), (10.0, 300.0, None), (0.0, 300.0, None)]);
    let p = predict(&s, &lib, &w);
    let (on, off) = (peaks(&p, PeakKind::On)[0], peaks(&p, PeakKind::Off)[0]);
    assert!(on.current_pa < -10.0, "on {on:?}");
    assert!(
        (off.current_pa / on.current_pa - 1.0).abs() < 0.3,
        "on {on:?} off {off:?}"
    );
    let t_half = half_decay_ms(&p, &on);
    assert!((3.0..60.0).contains(&t_half), "half-decay {t_half} ms");
}

#[test]
fn sine_is_answered_at_twice_its_frequency() {
    // Fig 3A: a 100 Hz sine about 5 µm gives a current oscillating at 200 Hz.
    let (s, lib) = (scene(), library());
    let mut cmd = vec![(0.0, 50.0, None), (5.0, 300.0, None)];
    cmd.truncate(2);
    let mut w = stimulus(&cmd);
    let start = w.len();
    let n = 2000;
    let base = *w.last().unwrap();
    w.extend((0..n).map(|i| base + (2.0 * std::f64::consts::PI * 100.0 * i as f64 / RATE).sin()));
    let p = predict(&s, &lib, &w);
    let x = &p.current_mean_pa[start + 500..];
    let f = dominant_hz(x);
    assert!((f - 200.0).abs() < 10.0, "dominant {f} Hz");
}

#[test]
fn slower_ramps_give_smaller_peaks() {
    // Fig 3C: ramps to 8 µm; the peak falls with the ramp's speed.
    let (s, lib) = (scene(), library());
    let on: Vec<f64> = [106.0, 320.0, 1000.0]
        .iter()
        .map(|&v| {
            let w = stimulus(&[(0.0, 50.0, None), (8.0, 150.0, Some(v))]);
            peaks(&predict(&s, &lib, &w), PeakKind::On)[0]
                .current_pa
                .abs()
        })
        .collect();
    assert!(on[0] < on[1] && on[1] < on[2], "{on:?}");
}

#[test]
fn pre_indentation_raises_the_on_current_by_recruiting_more_channels() {
    // Fig 4: the same 5 µm step from 5 µm gives a larger on-current than from rest, with
    // more channels recruited. Fig 4C: the off-steps are identical (10 µm → rest, each
    // after 300 ms at 10 µm), so the off-currents differ by less than their spread across
    // realizations — adaptation has erased the memory of the pre-step.
    let (s, lib) = (scene(), library());
    let pre = stimulus(&[
        (0.0, 50.0, None),
        (5.0, 500.0, None),
        (10.0, 300.0, None),
        (0.0, 300.0, None),
    ]);
    let nopre = stimulus(&[(0.0, 550.0, None), (5.0, 300.0, None), (0.0, 300.0, None)]);
    let total = stimulus(&[(0.0, 550.0, None), (10.0, 300.0, None), (0.0, 300.0, None)]);
    let (a, b, c) = (
        predict(&s, &lib, &pre),
        predict(&s, &lib, &nopre),
        predict(&s, &lib, &total),
    );
    let (on_a, on_b) = (peaks(&a, PeakKind::On)[1], peaks(&b, PeakKind::On)[0]);
    let gain = on_a.current_pa / on_b.current_pa;
    assert!(gain > 1.15, "gain {gain}: {on_a:?} vs {on_b:?}");
    let at_a = (on_a.t_ms * RATE / 1000.0) as usize;
    let at_b = (on_b.t_ms * RATE / 1000.0) as usize;
    let (ra, rb) = (
        recruited(&s, &lib, &pre, at_a, 0.5),
        recruited(&s, &lib, &nopre, at_b, 0.5),
    );
    assert!(ra > rb, "recruited {ra} vs {rb}");
    let (off_a, off_c) = (peaks(&a, PeakKind::Off)[0], peaks(&c, PeakKind::Off)[0]);
    let spread = sd_at(&a, &off_a).min(sd_at(&c, &off_c));
    eprintln!(
        "gain {gain:.2}, recruited {ra} vs {rb}; off {:.2} ± {:.2} vs {:.2} ± {:.2}",
        off_a.current_pa,
        sd_at(&a, &off_a),
        off_c.current_pa,
        sd_at(&c, &off_c)
    );
    assert!(off_a.current_pa < -10.0, "{off_a:?}");
    assert!(
        (off_a.current_pa - off_c.current_pa).abs() < spread,
        "{off_a:?} vs {off_c:?}, spread {spread}"
    );
}

#[test]
fn peak_and_decay_time_grow_with_tau() {
    // Appendix 13: both the peak current and its half-decay time rise with τ.
    let lib = library();
    let w = stimulus(&[(0.0, 50.0, None), (10.0, 300.0, None)]);
    let mut last = (0.0, 0.0);
    for tau in [0.7, 1.4, 2.8] {
        let mut s = scene();
        s.channels.tau_ms = tau;
        let p = predict(&s, &lib, &w);
        let on = peaks(&p, PeakKind::On)[0];
        let now = (on.current_pa.abs(), half_decay_ms(&p, &on));
        assert!(
            now.0 > last.0 && now.1 > last.1,
            "τ {tau}: {now:?} after {last:?}"
        );
        last = now;
    }
}

#[test]
fn pressure_raises_displacement_clamp_peaks_and_lowers_force_clamp_peaks() {
    // Fig 5 (p = 1.6 vs 40 kPa). Fig 5D: under displacement clamp the peak rises with p;
    // under force clamp it falls. Fig 5B: at the same force the soft worm is indented far
    // deeper. (The absolute displacement-clamp currents are not "similar" here: the stiff
    // worm's 8 µm on-peak is about twice the soft one's; Fig 5C compares currents each
    // normalized by its own mean. docs/VALIDATION.md, Channels.)
    let stiff = scene();
    let mut soft = scene();
    soft.mechanics.pressure_kpa = 1.6;
    let (ls, lf) = (library(), library_of(&soft));
    let w = stimulus(&[(0.0, 50.0, None), (8.0, 300.0, None)]);
    let ds = peaks(&predict(&stiff, &ls, &w), PeakKind::On)[0].current_pa;
    let df = peaks(&predict(&soft, &lf, &w), PeakKind::On)[0].current_pa;
    // The force that indents the soft worm by 8 µm, with the same time course.
    let force = lf.force_at(8.0);
    let f: Vec<f64> = w.iter().map(|x| force * x / 8.0).collect();
    let ws = wormtouch::predict::depth_from_force(&ls, &f);
    let wf = wormtouch::predict::depth_from_force(&lf, &f);
    let (depth_s, depth_f) = (*ws.last().unwrap(), *wf.last().unwrap());
    let fs = peaks(&predict(&stiff, &ls, &ws), PeakKind::On)[0].current_pa;
    let ff = peaks(&predict(&soft, &lf, &wf), PeakKind::On)[0].current_pa;
    eprintln!(
        "displacement clamp 8 µm: stiff {ds:.2}, soft {df:.2} pA; force clamp {force:.2} µN: \
         stiff {fs:.2} pA at {depth_s:.2} µm, soft {ff:.2} pA at {depth_f:.2} µm"
    );
    assert!((depth_f - 8.0).abs() < 0.05, "soft depth {depth_f}");
    assert!(depth_f > 3.0 * depth_s, "depths {depth_s} vs {depth_f}");
    assert!(
        df < -5.0 && ds < df,
        "displacement clamp: stiff {ds} vs soft {df}"
    );
    assert!(fs < -1.0 && ff < fs, "force clamp: stiff {fs} vs soft {ff}");
}

#[test]
fn larger_beads_give_larger_peaks() {
    // Fig 7D: the peak current rises (about 20 %) from R_b = 3 to 10 µm. R_b = 3 µm does
    // not converge on the fast mesh yet, so this compares 5 and 10 µm, for steps of 2, 4
    // and 6 µm (at 8–10 µm the two are within a few per cent: docs/VALIDATION.md).
    let big = scene();
    let mut small = scene();
    small.mechanics.bead_radius_um = 5.0;
    let (lb, ls) = (library(), library_of(&small));
    for depth in [2.0, 4.0, 6.0] {
        let w = stimulus(&[(0.0, 50.0, None), (depth, 300.0, None)]);
        let pb = peaks(&predict(&big, &lb, &w), PeakKind::On)[0].current_pa;
        let ps = peaks(&predict(&small, &ls, &w), PeakKind::On)[0].current_pa;
        eprintln!("{depth} µm: R_b 10: {pb:.2} pA, R_b 5: {ps:.2} pA");
        assert!(
            ps < -2.0 && pb.abs() > ps.abs(),
            "{depth} µm: R_b 10: {pb}, R_b 5: {ps}"
        );
    }
}

/// Frequency of the largest DFT bin at or above 20 Hz (linear trend removed), Hz.
fn dominant_hz(x: &[f64]) -> f64 {
    let n = x.len();
    let nf = n as f64;
    let mean_t = (nf - 1.0) / 2.0;
    let mean_x = x.iter().sum::<f64>() / nf;
    let cov: f64 = x
        .iter()
        .enumerate()
        .map(|(i, v)| (i as f64 - mean_t) * (v - mean_x))
        .sum();
    let var: f64 = (0..n).map(|i| (i as f64 - mean_t).powi(2)).sum();
    let slope = cov / var;
    let mut best = (0.0, 0.0);
    for k in ((20.0 * nf / RATE).ceil() as usize).max(1)..n / 2 {
        let (mut re, mut im) = (0.0, 0.0);
        for (i, v) in x.iter().enumerate() {
            let d = v - mean_x - slope * (i as f64 - mean_t);
            let ph = 2.0 * std::f64::consts::PI * (k * i) as f64 / nf;
            re += d * ph.cos();
            im -= d * ph.sin();
        }
        if re * re + im * im > best.1 {
            best = (k as f64 * RATE / nf, re * re + im * im);
        }
    }
    best.0
}
