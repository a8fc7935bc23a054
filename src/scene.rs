//! Scenes: everything that fixes the mechanics and the channel population.
//!
//! A scene is read from TOML (the key names of `DESIGN.md` are a contract: add keys, never
//! rename them). Every field has a default, so an empty file is the paper's stiff-worm scene
//! (E = 4 MPa, p = 40 kPa, R_out = 25 µm, t = 1 µm, R_b = 10 µm). Scenes hash to a key
//! ([`Scene::key`], [`Scene::mechanics_key`]) so that same scene means same answer, and the
//! deformation library can be cached on disk under the mechanics key.

use std::path::Path;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::rig::RigSettings;

/// Why a scene file was refused. Messages name the file, the line and the key.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The file could not be read.
    #[error("{path}: cannot read scene file: {source}")]
    Io {
        /// The scene file.
        path: String,
        /// The underlying I/O error.
        source: std::io::Error,
    },
    /// The TOML did not parse into a scene (unknown key, wrong type, bad value).
    #[error("{path}: {message}")]
    Parse {
        /// The scene file.
        path: String,
        /// toml's message, which carries the line, the column and the key.
        message: String,
    },
    /// A value parsed but lies outside the range the model supports.
    #[error("{path}: [{section}] {key} = {value}: {expected}")]
    OutOfRange {
        /// The scene file (or `<scene>` for one built in code).
        path: String,
        /// The TOML table, e.g. `mechanics`.
        section: &'static str,
        /// The key, e.g. `pressure_kpa`.
        key: &'static str,
        /// The value found.
        value: f64,
        /// What was expected, e.g. `expected 0 ≤ pressure_kpa ≤ 200`.
        expected: String,
    },
    /// The scene (or one of its sections) did not serialize, so it has no key or no TOML
    /// text: the caller must not compare, cache or write it under a made-up one.
    #[error("scene: cannot write {what}: {message}")]
    Serialize {
        /// What was being written, e.g. `the canonical JSON of the mechanics section`.
        what: &'static str,
        /// The serializer's message.
        message: String,
    },
}

/// How the lower part of the body wall is held (MODEL.md section 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Gluing {
    /// The whole lower half is held at its pressurized position (the paper's main text).
    LowerHalf,
    /// Only the bottom generatrix is held (Appendix 6).
    BottomLine,
}

/// What closes the ends of the cylinder.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Ends {
    /// Free ends: no axial force (the paper's main text).
    Free,
    /// Ends closed by plugs, so pressure acts on them (Appendix 7).
    Plugged,
}

/// Mesh resolution presets of the finite-element model, coarse to fine.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MeshPreset {
    /// Within a few per cent of the reference, for interactive use.
    Fast,
    /// Within 1 % of the reference; the default.
    Standard,
    /// Finer than standard, for validation.
    Fine,
    /// The converged reference the others are measured against.
    Reference,
}

impl std::fmt::Display for MeshPreset {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            MeshPreset::Fast => "fast",
            MeshPreset::Standard => "standard",
            MeshPreset::Fine => "fine",
            MeshPreset::Reference => "reference",
        })
    }
}

impl std::str::FromStr for MeshPreset {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "fast" => Ok(MeshPreset::Fast),
            "standard" => Ok(MeshPreset::Standard),
            "fine" => Ok(MeshPreset::Fine),
            "reference" => Ok(MeshPreset::Reference),
            other => Err(format!(
                "unknown mesh preset {other:?}: expected fast, standard, fine or reference"
            )),
        }
    }
}

/// The body wall, its pressure and the bead (MODEL.md section 1). Radii and thickness are
/// the **pressurized** ones; the stress-free geometry is found by the mechanics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MechanicsScene {
    /// Young's modulus E of the shell, MPa.
    pub youngs_modulus_mpa: f64,
    /// Poisson ratio ν of the shell.
    pub poisson_ratio: f64,
    /// Internal gauge pressure p, kPa, constant during indentation.
    pub pressure_kpa: f64,
    /// Outer radius after pressurization, µm.
    pub outer_radius_um: f64,
    /// Wall thickness after pressurization, µm.
    pub thickness_um: f64,
    /// Length of the cylinder after pressurization, µm.
    pub length_um: f64,
    /// Radius of the rigid spherical bead, µm.
    pub bead_radius_um: f64,
    /// How the lower part is held.
    pub gluing: Gluing,
    /// What closes the ends.
    pub ends: Ends,
    /// External (atmospheric) pressure on the outer surface, kPa (Appendix 3).
    pub atmospheric_kpa: f64,
    /// Mesh resolution.
    pub preset: MeshPreset,
}

impl Default for MechanicsScene {
    fn default() -> Self {
        MechanicsScene {
            youngs_modulus_mpa: 4.0,
            poisson_ratio: 0.3,
            pressure_kpa: 40.0,
            outer_radius_um: 25.0,
            thickness_um: 1.0,
            length_um: 1000.0,
            bead_radius_um: 10.0,
            gluing: Gluing::LowerHalf,
            ends: Ends::Free,
            atmospheric_kpa: 0.0,
            preset: MeshPreset::Standard,
        }
    }
}

impl MechanicsScene {
    /// Mid-surface radius R = R_out − t/2 after pressurization, µm.
    pub fn mid_radius_um(&self) -> f64 {
        self.outer_radius_um - 0.5 * self.thickness_um
    }
}

/// Where the touch receptor neuron runs (MODEL.md section 2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NeuronScene {
    /// Angle of the neurite around the body, measured from the bead's line, degrees.
    pub angle_deg: f64,
    /// The cell body lies this far posterior of the bead, µm.
    pub cell_body_offset_um: f64,
    /// Length of the neurite, running anterior from the cell body, µm.
    pub length_um: f64,
}

impl Default for NeuronScene {
    fn default() -> Self {
        NeuronScene {
            angle_deg: 0.0,
            cell_body_offset_um: 108.0,
            length_um: 500.0,
        }
    }
}

/// Which channel model the population uses (MODEL.md section 2, "Variants").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ChannelModel {
    /// Gating by the magnitude of the tangential force (the paper's default).
    Symmetric,
    /// Gating by the projection of the force on a per-channel direction (Eq 13).
    Directional,
    /// Quadratic free energy, g1 = 0 and g2 x² (Appendix 9).
    Quadratic,
    /// Filaments tangential to the membrane at t = 0 (Appendix 13).
    TangentialInitial,
    /// Filaments kept tangential at all times (Appendix 13).
    TangentialAlways,
    /// Reconstruction of the mean-field model of Eastwood et al. 2015 (not in the paper).
    MeanField,
}

/// The channel population and its gating parameters (MODEL.md section 2, Appendix 12).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ChannelScene {
    /// Which channel model.
    pub model: ChannelModel,
    /// Number of realizations of the quenched disorder.
    pub realizations: usize,
    /// Seed of the population's random generator.
    pub seed: u64,
    /// Resting free-energy offset g0 (βΔG at zero force); calibrated, see docs/.
    pub g0: f64,
    /// Force coupling g1 of the symmetric model, per filament length; calibrated, see docs/.
    pub g1: f64,
    /// Coupling g2 of the directional (Eq 13) and quadratic (Appendix 9) models.
    pub g2: f64,
    /// Apply the Heaviside cut of Eq 36 in the directional model.
    pub directional_cut: bool,
    /// Filament relaxation time τ, ms.
    pub tau_ms: f64,
    /// Base rate r_cs of C→S, 1/ms.
    pub r_cs_per_ms: f64,
    /// Exponent b of the C–S rates.
    pub b: f64,
    /// Base rate r_so of S→O, 1/ms.
    pub r_so_per_ms: f64,
    /// Exponent d of the S–O rates.
    pub d: f64,
    /// Split a of ΔG_oc between the S–O and S–C barriers.
    pub a: f64,
    /// Single-channel current of the open state at −60 mV, pA (negative: inward).
    pub i_open_pa: f64,
    /// Ratio i_s / i_o of the subconductance state's current.
    pub i_sub_ratio: f64,
    /// Use the printed (uncorrected) R_os exponent (1+d)G; off by default (MODEL.md).
    pub printed_r_os: bool,
    /// Mean of ln(inter-punctum interval / µm).
    pub ipi_log_mean: f64,
    /// Standard deviation of ln(inter-punctum interval / µm).
    pub ipi_log_sd: f64,
    /// Intervals at or above this are redrawn, µm.
    pub ipi_max_um: f64,
}

impl Default for ChannelScene {
    fn default() -> Self {
        ChannelScene {
            model: ChannelModel::Symmetric,
            realizations: 64,
            seed: 1,
            // Calibrated on the default scene (docs/channels.md): resting open fraction
            // 1.96 %, a 10 µm step gives ≈ 39 pA, pre-indentation gain ≈ 1.7, and the
            // pre-indented step above the matched one from Δ = 1 µm (Fig 4D).
            g0: 7.2,
            g1: 1500.0,
            g2: 1500.0,
            directional_cut: false,
            tau_ms: 1.4,
            r_cs_per_ms: 1.0 / 69.5,
            b: -0.75,
            r_so_per_ms: 1.0 / 18.0,
            d: -0.56,
            a: 0.50,
            i_open_pa: -1.6,
            i_sub_ratio: 0.71,
            printed_r_os: false,
            ipi_log_mean: 0.2,
            ipi_log_sd: 2.34,
            ipi_max_um: 15.0,
        }
    }
}

/// A whole scene: mechanics, neuron placement, channels and rig settings.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Scene {
    /// The body wall, pressure and bead.
    pub mechanics: MechanicsScene,
    /// Where the neuron runs.
    pub neuron: NeuronScene,
    /// The channel population.
    pub channels: ChannelScene,
    /// Rig calibration settings.
    pub rig: RigSettings,
}

impl Scene {
    /// Reads and validates a scene file.
    pub fn from_file(path: &Path) -> Result<Scene, SceneError> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| SceneError::Io {
            path: shown.clone(),
            source,
        })?;
        Scene::from_toml_str(&text, &shown)
    }

    /// Reads a rig profile: the `[rig]` table of a TOML file (a file of its own, such as
    /// `rigs/goodman-lab.toml`, or a scene), validated as a scene's would be. A file without
    /// a `[rig]` table is refused.
    pub fn read_rig_profile(path: &Path) -> Result<RigSettings, SceneError> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| SceneError::Io {
            path: shown.clone(),
            source,
        })?;
        let table: toml::Table = toml::from_str(&text).map_err(|e| SceneError::Parse {
            path: shown.clone(),
            message: e.to_string().trim_end().to_string(),
        })?;
        if !table.contains_key("rig") {
            return Err(SceneError::Parse {
                path: shown,
                message: "no [rig] table: a rig profile sets volts_per_um, [rig.traces], \
                          command_is_filtered and stimulator_dac_channel under [rig] \
                          (docs/rig.md)"
                    .to_string(),
            });
        }
        Ok(Scene::from_toml_str(&text, &shown)?.rig)
    }

    /// Parses and validates a scene from TOML text; `origin` names it in messages.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Scene, SceneError> {
        let scene: Scene = toml::from_str(text).map_err(|e| SceneError::Parse {
            path: origin.to_string(),
            message: e.to_string().trim_end().to_string(),
        })?;
        scene.validate(origin)?;
        Ok(scene)
    }

    /// Checks every value against the range the model supports.
    pub fn validate(&self, origin: &str) -> Result<(), SceneError> {
        let m = &self.mechanics;
        let c = &self.channels;
        let n = &self.neuron;
        let checks: [(&'static str, &'static str, f64, f64, f64); 19] = [
            (
                "mechanics",
                "youngs_modulus_mpa",
                m.youngs_modulus_mpa,
                1e-3,
                1e3,
            ),
            ("mechanics", "poisson_ratio", m.poisson_ratio, 0.0, 0.49),
            ("mechanics", "pressure_kpa", m.pressure_kpa, 0.0, 200.0),
            (
                "mechanics",
                "outer_radius_um",
                m.outer_radius_um,
                5.0,
                200.0,
            ),
            ("mechanics", "thickness_um", m.thickness_um, 0.1, 10.0),
            ("mechanics", "length_um", m.length_um, 50.0, 5000.0),
            ("mechanics", "bead_radius_um", m.bead_radius_um, 0.5, 50.0),
            (
                "mechanics",
                "atmospheric_kpa",
                m.atmospheric_kpa,
                0.0,
                200.0,
            ),
            ("neuron", "angle_deg", n.angle_deg, -180.0, 180.0),
            (
                "neuron",
                "cell_body_offset_um",
                n.cell_body_offset_um,
                -2000.0,
                2000.0,
            ),
            ("neuron", "length_um", n.length_um, 1.0, 5000.0),
            ("channels", "tau_ms", c.tau_ms, 1e-3, 1e4),
            ("channels", "r_cs_per_ms", c.r_cs_per_ms, 1e-9, 1e6),
            ("channels", "r_so_per_ms", c.r_so_per_ms, 1e-9, 1e6),
            ("channels", "a", c.a, 0.0, 1.0),
            ("channels", "i_sub_ratio", c.i_sub_ratio, 0.0, 1.0),
            ("channels", "ipi_log_sd", c.ipi_log_sd, 0.0, 10.0),
            ("channels", "ipi_max_um", c.ipi_max_um, 0.01, 1000.0),
            ("rig", "volts_per_um", self.rig.volts_per_um, 1e-3, 100.0),
        ];
        for (section, key, value, lo, hi) in checks {
            if !(value.is_finite() && value >= lo && value <= hi) {
                return Err(SceneError::OutOfRange {
                    path: origin.to_string(),
                    section,
                    key,
                    value,
                    expected: format!("expected {lo} ≤ {key} ≤ {hi}"),
                });
            }
        }
        if m.thickness_um >= m.outer_radius_um {
            return Err(SceneError::OutOfRange {
                path: origin.to_string(),
                section: "mechanics",
                key: "thickness_um",
                value: m.thickness_um,
                expected: format!(
                    "expected thickness below outer_radius_um = {}",
                    m.outer_radius_um
                ),
            });
        }
        if !(1..=4096).contains(&c.realizations) {
            return Err(SceneError::OutOfRange {
                path: origin.to_string(),
                section: "channels",
                key: "realizations",
                value: c.realizations as f64,
                expected: "expected 1 ≤ realizations ≤ 4096".to_string(),
            });
        }
        for (key, value) in [
            ("g0", c.g0),
            ("g1", c.g1),
            ("g2", c.g2),
            ("b", c.b),
            ("d", c.d),
        ] {
            if !value.is_finite() {
                return Err(SceneError::OutOfRange {
                    path: origin.to_string(),
                    section: "channels",
                    key,
                    value,
                    expected: "expected a finite number".to_string(),
                });
            }
        }
        Ok(())
    }

    /// Hex SHA-256 of the whole scene's canonical JSON: same key, same prediction. An
    /// error if the scene does not serialize.
    pub fn key(&self) -> Result<String, SceneError> {
        hash_json(self, "the canonical JSON of the scene")
    }

    /// Hex SHA-256 of the mechanics section alone: the deformation library depends on
    /// nothing else (the library covers a patch of angles, so the neuron angle is not in it).
    /// An error if the section does not serialize.
    pub fn mechanics_key(&self) -> Result<String, SceneError> {
        hash_json(
            &self.mechanics,
            "the canonical JSON of the mechanics section",
        )
    }

    /// The scene as TOML text (for attachments and `--print-scene`); an error if it does
    /// not serialize as TOML.
    pub fn to_toml_string(&self) -> Result<String, SceneError> {
        toml::to_string(self).map_err(|e| SceneError::Serialize {
            what: "the scene as TOML",
            message: e.to_string(),
        })
    }
}

/// Hex SHA-256 of `value`'s JSON. serde_json of plain structs is deterministic (fields in
/// declaration order) and floats print in shortest round-trip form, so equal scenes hash
/// equal; a value that does not serialize (a map with non-string keys, a failing custom
/// `Serialize`) is an error naming `what`, never the hash of an empty input.
fn hash_json<T: Serialize>(value: &T, what: &'static str) -> Result<String, SceneError> {
    let bytes = serde_json::to_vec(value).map_err(|e| SceneError::Serialize {
        what,
        message: e.to_string(),
    })?;
    Ok(hex::encode(Sha256::digest(&bytes)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_file_is_the_stiff_worm() {
        let s = Scene::from_toml_str("", "<empty>").unwrap();
        assert_eq!(s.mechanics.pressure_kpa, 40.0);
        assert_eq!(s.mechanics.youngs_modulus_mpa, 4.0);
        assert_eq!(s.mechanics.mid_radius_um(), 24.5);
        assert_eq!(s.rig.volts_per_um, 0.418);
    }

    #[test]
    fn unknown_key_names_line_and_key() {
        let err = Scene::from_toml_str("[mechanics]\npresure_kpa = 3\n", "s.toml")
            .unwrap_err()
            .to_string();
        assert!(err.contains("s.toml"), "{err}");
        assert!(err.contains("line 2"), "{err}");
        assert!(err.contains("presure_kpa"), "{err}");
    }

    #[test]
    fn out_of_range_names_key_and_range() {
        let err = Scene::from_toml_str("[mechanics]\npoisson_ratio = 0.7\n", "s.toml")
            .unwrap_err()
            .to_string();
        assert!(err.contains("poisson_ratio = 0.7"), "{err}");
        assert!(err.contains("0.49"), "{err}");
    }

    #[test]
    fn shipped_rig_profiles_read_as_documented() {
        let rig = |name: &str| {
            Scene::read_rig_profile(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(name))
                .unwrap()
        };
        // The paper's Methods: 0.418 V/µm; the lab's analysis code: 0.408 V/µm, traces
        // 1 = current, 2 = efference copy after the LPF-8 Bessel, 3 = photodiode.
        assert_eq!(rig("rigs/paper.toml").volts_per_um, 0.418);
        let lab = rig("rigs/goodman-lab.toml");
        assert_eq!(lab.volts_per_um, 0.408);
        assert!(lab.command_is_filtered);
        assert_eq!(
            lab.traces.to_overrides(),
            "current=1:A,command=2:V,photodiode=3:V"
        );
        let old = rig("rigs/goodman-lab-2trace.toml");
        assert_eq!(
            old.traces.to_overrides(),
            "current=1:A,command=none,photodiode=2:V"
        );
        // A profile changes the scene key only where it departs from the defaults.
        let mut scene = Scene::default();
        let key = scene.key().unwrap();
        scene.rig = rig("rigs/paper.toml");
        scene.rig.name.clear();
        assert_eq!(scene.key().unwrap(), key);
        let dir = tempfile::tempdir().unwrap();
        let bare = dir.path().join("bare.toml");
        std::fs::write(&bare, "[mechanics]\npressure_kpa = 1.6\n").unwrap();
        let e = Scene::read_rig_profile(&bare).unwrap_err().to_string();
        assert!(e.contains("no [rig] table"), "{e}");
        let typo = dir.path().join("typo.toml");
        std::fs::write(&typo, "[rig.traces]\ncurent = { position = 1 }\n").unwrap();
        let e = Scene::read_rig_profile(&typo).unwrap_err().to_string();
        assert!(e.contains("curent"), "{e}");
    }

    #[test]
    fn keys_change_with_content() {
        let a = Scene::default();
        let mut b = Scene::default();
        let key = |s: &Scene| s.key().unwrap();
        let mech = |s: &Scene| s.mechanics_key().unwrap();
        assert_eq!(key(&a), key(&b));
        b.neuron.angle_deg = 10.0;
        assert_ne!(key(&a), key(&b));
        assert_eq!(mech(&a), mech(&b));
        b.mechanics.pressure_kpa = 1.6;
        assert_ne!(mech(&a), mech(&b));
    }

    /// The key is the SHA-256 of the canonical JSON: the digest of the empty input (what
    /// an unserializable scene used to hash to) is never a key, and a value that does not
    /// serialize is an error naming what was being hashed.
    #[test]
    fn key_is_the_digest_of_the_json_and_a_failure_is_an_error() {
        let scene = Scene::default();
        let json = serde_json::to_vec(&scene).unwrap();
        assert_eq!(scene.key().unwrap(), hex::encode(Sha256::digest(&json)));
        // SHA-256 of no bytes (FIPS 180-2 test vector).
        let empty = "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855";
        assert_ne!(scene.key().unwrap(), empty);
        let mut bad = std::collections::BTreeMap::new();
        bad.insert((1u8, 2u8), 3.0f64);
        match hash_json(&bad, "a test map") {
            Err(SceneError::Serialize { what, message }) => {
                assert_eq!(what, "a test map");
                assert!(message.contains("key must be a string"), "{message}");
            }
            other => panic!("expected a serialize error, got {other:?}"),
        }
        let text = scene.to_toml_string().unwrap();
        assert_eq!(Scene::from_toml_str(&text, "<written>").unwrap(), scene);
    }
}
