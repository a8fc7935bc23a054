//! The channel parameters a fit may free, their bounds, and the bounded transform the
//! optimizer works in.
//!
//! Levenberg–Marquardt is unconstrained, so each free parameter x ∈ [lo, hi] is moved
//! through an internal variable u with `x = lo + (hi − lo)(1 + sin u)/2` (MINUIT's and
//! lmfit's transform): every u is a valid x, and x reaches a bound at a finite u. Positive
//! parameters spanning decades (g1, τ, the rates) are bounded in ln x the same way, so the
//! optimizer's steps are relative. The paper's bounds are kept (b, d ∈ [−1, 0];
//! a, i_s/i_o ∈ [0, 1]); the others are the scene's own validation ranges.

use serde::Serialize;

use crate::scene::ChannelScene;

/// A channel parameter a fit may free (`--free` names in brackets).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FitParam {
    /// Resting free-energy offset g0 (`g0`).
    G0,
    /// Force coupling g1 of the symmetric model (`g1`).
    G1,
    /// Filament relaxation time τ, ms (`tau`).
    Tau,
    /// Base rate r_cs of C→S, 1/ms (`r_cs`).
    RCs,
    /// Exponent b of the C–S rates (`b`).
    B,
    /// Base rate r_so of S→O, 1/ms (`r_so`).
    RSo,
    /// Exponent d of the S–O rates (`d`).
    D,
    /// Split a of ΔG_oc between the barriers (`a`).
    A,
    /// Subconductance ratio i_s/i_o (`is_io`).
    IsIo,
}

/// How a parameter's range is mapped.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Scale {
    /// Bounded in x.
    Linear,
    /// Bounded in ln x (x > 0).
    Log,
}

impl FitParam {
    /// Every parameter, in the order of the scene file.
    pub const ALL: [FitParam; 9] = [
        FitParam::G0,
        FitParam::G1,
        FitParam::Tau,
        FitParam::RCs,
        FitParam::B,
        FitParam::RSo,
        FitParam::D,
        FitParam::A,
        FitParam::IsIo,
    ];

    /// The default free set: the resting offset, the force coupling, τ and both base
    /// rates (what a step family constrains best; b, d, a and i_s/i_o stay at the paper's
    /// means).
    pub const DEFAULT_FREE: [FitParam; 5] = [
        FitParam::G0,
        FitParam::G1,
        FitParam::Tau,
        FitParam::RCs,
        FitParam::RSo,
    ];

    /// The name `--free` takes.
    pub fn name(self) -> &'static str {
        match self {
            FitParam::G0 => "g0",
            FitParam::G1 => "g1",
            FitParam::Tau => "tau",
            FitParam::RCs => "r_cs",
            FitParam::B => "b",
            FitParam::RSo => "r_so",
            FitParam::D => "d",
            FitParam::A => "a",
            FitParam::IsIo => "is_io",
        }
    }

    /// The key of the scene file's `[channels]` table it is stored under.
    pub fn scene_key(self) -> &'static str {
        match self {
            FitParam::G0 => "g0",
            FitParam::G1 => "g1",
            FitParam::Tau => "tau_ms",
            FitParam::RCs => "r_cs_per_ms",
            FitParam::B => "b",
            FitParam::RSo => "r_so_per_ms",
            FitParam::D => "d",
            FitParam::A => "a",
            FitParam::IsIo => "i_sub_ratio",
        }
    }

    /// Its unit, for tables ("" when dimensionless).
    pub fn unit(self) -> &'static str {
        match self {
            FitParam::Tau => "ms",
            FitParam::RCs | FitParam::RSo => "1/ms",
            _ => "",
        }
    }

    /// Parses one `--free` name.
    pub fn parse(name: &str) -> Option<FitParam> {
        FitParam::ALL.into_iter().find(|p| p.name() == name.trim())
    }

    /// Parses a comma-separated `--free` list (no repeats, at least one).
    pub fn parse_list(text: &str) -> Result<Vec<FitParam>, String> {
        let mut out: Vec<FitParam> = Vec::new();
        for name in text.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let p = FitParam::parse(name).ok_or_else(|| {
                format!(
                    "--free: unknown parameter {name:?}; the parameters are {}",
                    FitParam::ALL.map(FitParam::name).join(", ")
                )
            })?;
            if out.contains(&p) {
                return Err(format!("--free: {name} is named twice"));
            }
            out.push(p);
        }
        if out.is_empty() {
            return Err("--free: name at least one parameter".to_string());
        }
        out.sort();
        Ok(out)
    }

    /// Its value in a scene's channel section.
    pub fn get(self, c: &ChannelScene) -> f64 {
        match self {
            FitParam::G0 => c.g0,
            FitParam::G1 => c.g1,
            FitParam::Tau => c.tau_ms,
            FitParam::RCs => c.r_cs_per_ms,
            FitParam::B => c.b,
            FitParam::RSo => c.r_so_per_ms,
            FitParam::D => c.d,
            FitParam::A => c.a,
            FitParam::IsIo => c.i_sub_ratio,
        }
    }

    /// Sets its value in a scene's channel section.
    pub fn set(self, c: &mut ChannelScene, value: f64) {
        let slot = match self {
            FitParam::G0 => &mut c.g0,
            FitParam::G1 => &mut c.g1,
            FitParam::Tau => &mut c.tau_ms,
            FitParam::RCs => &mut c.r_cs_per_ms,
            FitParam::B => &mut c.b,
            FitParam::RSo => &mut c.r_so_per_ms,
            FitParam::D => &mut c.d,
            FitParam::A => &mut c.a,
            FitParam::IsIo => &mut c.i_sub_ratio,
        };
        *slot = value;
    }

    /// The range the fit keeps it in, [lo, hi].
    pub fn bounds(self) -> (f64, f64) {
        match self {
            FitParam::G0 => (-50.0, 50.0),
            FitParam::G1 => (1.0, 1e6),
            FitParam::Tau => (1e-3, 1e4),
            FitParam::RCs | FitParam::RSo => (1e-9, 1e6),
            FitParam::B | FitParam::D => (-1.0, 0.0),
            FitParam::A | FitParam::IsIo => (0.0, 1.0),
        }
    }

    fn scale(self) -> Scale {
        match self {
            FitParam::G1 | FitParam::Tau | FitParam::RCs | FitParam::RSo => Scale::Log,
            _ => Scale::Linear,
        }
    }

    /// The range in the coordinate the transform is linear in (x, or ln x).
    fn mapped_bounds(self) -> (f64, f64) {
        let (lo, hi) = self.bounds();
        match self.scale() {
            Scale::Linear => (lo, hi),
            Scale::Log => (lo.ln(), hi.ln()),
        }
    }

    /// x for internal u.
    pub fn from_internal(self, u: f64) -> f64 {
        let (lo, hi) = self.mapped_bounds();
        let y = lo + (hi - lo) * 0.5 * (1.0 + u.sin());
        let x = match self.scale() {
            Scale::Linear => y,
            Scale::Log => y.exp(),
        };
        let (blo, bhi) = self.bounds();
        x.clamp(blo, bhi)
    }

    /// Internal u for x (x clamped into the bounds first), in [−π/2, π/2].
    pub fn to_internal(self, x: f64) -> f64 {
        let (blo, bhi) = self.bounds();
        let x = x.clamp(blo, bhi);
        let y = match self.scale() {
            Scale::Linear => x,
            Scale::Log => x.ln(),
        };
        let (lo, hi) = self.mapped_bounds();
        (2.0 * (y - lo) / (hi - lo) - 1.0).clamp(-1.0, 1.0).asin()
    }

    /// dx/du at internal u (the transform's derivative; 0 at a bound).
    pub fn dx_du(self, u: f64) -> f64 {
        let (lo, hi) = self.mapped_bounds();
        let dy = 0.5 * (hi - lo) * u.cos();
        match self.scale() {
            Scale::Linear => dy,
            Scale::Log => self.from_internal(u) * dy,
        }
    }

    /// Whether `x` lies at a bound: within 1e-6 of the range (in the mapped coordinate).
    pub fn at_bound(self, x: f64) -> Option<Bound> {
        let (lo, hi) = self.mapped_bounds();
        let y = match self.scale() {
            Scale::Linear => x,
            Scale::Log => x.max(f64::MIN_POSITIVE).ln(),
        };
        let tol = 1e-6 * (hi - lo);
        if y <= lo + tol {
            Some(Bound::Lower)
        } else if y >= hi - tol {
            Some(Bound::Upper)
        } else {
            None
        }
    }
}

impl std::fmt::Display for FitParam {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Which bound a parameter ended at.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Bound {
    /// The lower bound.
    Lower,
    /// The upper bound.
    Upper,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_transform_round_trips_and_stays_in_bounds() {
        for p in FitParam::ALL {
            let (lo, hi) = p.bounds();
            let start = p.get(&ChannelScene::default());
            assert!(start > lo && start < hi, "{p}: paper mean {start} inside");
            let u = p.to_internal(start);
            let back = p.from_internal(u);
            assert!(
                (back - start).abs() <= 1e-12 * start.abs().max(1.0),
                "{p}: {start} → {u} → {back}"
            );
            for u in [-10.0, -1.6, 0.0, 1.5, 3.0, 100.0] {
                let x = p.from_internal(u);
                assert!(x >= lo && x <= hi, "{p}: u {u} gives {x}");
            }
            // The derivative against a central difference of the transform.
            for u in [-1.2, -0.3, 0.0, 0.4, 1.1] {
                let h = 1e-6;
                let num = (p.from_internal(u + h) - p.from_internal(u - h)) / (2.0 * h);
                let d = p.dx_du(u);
                assert!(
                    (d - num).abs() <= 1e-6 * d.abs().max(1e-12),
                    "{p}: dx/du {d} against {num} at u {u}"
                );
            }
            assert_eq!(p.at_bound(lo), Some(Bound::Lower));
            assert_eq!(p.at_bound(hi), Some(Bound::Upper));
            assert_eq!(p.at_bound(start), None);
        }
    }

    #[test]
    fn names_parse_and_map_to_scene_fields() {
        assert_eq!(
            FitParam::parse_list("tau, g0,b").unwrap(),
            vec![FitParam::G0, FitParam::Tau, FitParam::B]
        );
        assert!(FitParam::parse_list("g0,g0").unwrap_err().contains("twice"));
        assert!(FitParam::parse_list("g3").unwrap_err().contains("unknown"));
        assert!(FitParam::parse_list(" , ").is_err());
        let mut c = ChannelScene::default();
        for (i, p) in FitParam::ALL.into_iter().enumerate() {
            p.set(&mut c, 0.01 * (i + 1) as f64);
        }
        // Each parameter its own field: reading back gives what was set.
        for (i, p) in FitParam::ALL.into_iter().enumerate() {
            assert_eq!(p.get(&c), 0.01 * (i + 1) as f64, "{p}");
        }
        assert_eq!(c.i_sub_ratio, 0.09);
        assert_eq!(c.tau_ms, 0.03);
    }
}
