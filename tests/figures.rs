//! The numbers behind a few of the paper's figures, on the `fast` preset with few
//! realizations and a fresh cache in a temporary directory:
//! - Fig 2C: the finite-element force follows Eq 12 (written out here by hand) within the
//!   mechanics' tolerance (15 %) for w₀ = 2–10 µm;
//! - Fig 4D: a relative step from a 5 µm pre-indentation gives a larger on-current than
//!   the same step from rest for every Δ = 1–5 µm;
//! - Fig 7D: the on-peak of an 8 µm step rises with the bead radius (5 → 10 µm);
//! - the figure group renders PNG + SVG and its captions.

use wormtouch::figures::{self, FigureContext, FigureOptions, fig2, fig4, fig7, plot};
use wormtouch::scene::MeshPreset;

fn options(dir: &std::path::Path) -> FigureOptions {
    FigureOptions {
        preset: MeshPreset::Fast,
        realizations: 2,
        cache_dir: dir.to_path_buf(),
        w_max_um: 10.0,
    }
}

/// Eq 12 of the paper, independently of `mechanics::reference`: p in MPa, lengths in µm.
fn eq12(p: f64, r: f64, rb: f64, w: f64) -> f64 {
    0.76 * p * r * w * (1.0 + 2.1 * rb / r) * (1.0 + 0.66 * w / r)
}

#[test]
fn figure_numbers_fig2c_fig4d_fig7d() {
    let cache = tempfile::tempdir().unwrap();
    let out = tempfile::tempdir().unwrap();
    let mut quiet = |_: &str| {};
    let mut ctx = FigureContext::new(options(cache.path()), &mut quiet);

    // Fig 2C: Eq 12 overlay.
    let fig = fig2::build(&mut ctx).expect("fig2");
    let scene = ctx.scene();
    let lib = ctx.library(&scene.mechanics, "stiff worm").unwrap();
    let mut checked = 0;
    for (&w, &f) in lib.w_um.iter().zip(&lib.force_un) {
        if w >= 2.0 {
            let e = eq12(0.04, 25.0, 10.0, w);
            assert!((f / e - 1.0).abs() < 0.15, "w0 {w}: F {f} µN, Eq 12 {e} µN");
            checked += 1;
        }
    }
    assert!(checked >= 16, "{checked} depths checked");
    assert!(fig.checks.iter().all(|c| c.passed), "{:?}", fig.checks);
    let files = plot::render(&fig.panels, fig.columns, &out.path().join(fig.id)).unwrap();
    assert!(std::fs::read(&files[0]).unwrap().starts_with(b"\x89PNG"));
    let caps = figures::write_captions(out.path(), std::slice::from_ref(&fig)).unwrap();
    let md = std::fs::read_to_string(&caps[0]).unwrap();
    assert!(md.contains("Eq 12") && md.contains("fig2.png"), "{md}");
    assert_eq!(ctx.solves, 1, "one mechanics solve for fig2");

    // Fig 4D: pre-indented above matched, at every relative step Δ = 1–5 µm.
    let peaks = fig4::pre_indent_peaks(&mut ctx, &scene, "test").expect("fig4 peaks");
    assert_eq!(peaks.relative_um, vec![1.0, 2.0, 3.0, 4.0, 5.0]);
    for k in 0..5 {
        let (pre, std) = (peaks.pre_on_pa[k], peaks.std_on_pa[k]);
        assert!(
            std > 0.0 && pre > std,
            "Δ {}: pre-indented {pre} pA vs standard {std} pA",
            k + 1
        );
    }
    assert_eq!(ctx.solves, 1, "fig4 reuses the stiff worm's library");

    // Fig 7D: rise with bead radius.
    let p = fig7::peak_vs_bead(&mut ctx, &[5.0, 10.0], 8.0).expect("fig7 peaks");
    assert!(p[1] > p[0] && p[0] > 0.0, "peaks {p:?}");
    assert_eq!(ctx.solves, 2);
}
