//! The scene editor popup: the few scene parameters a person changes at the rig.
//!
//! It edits drafts of scene A (and the comparison scene B); nothing changes until the
//! draft is applied, which validates it like a scene file and starts a recomputation.

use crate::scene::{ChannelModel, MeshPreset, Scene};

/// One editable field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Field {
    /// Internal pressure, kPa (steps ×2).
    Pressure,
    /// Young's modulus, MPa (steps ×2).
    YoungsModulus,
    /// Bead radius, µm (steps of 1).
    BeadRadius,
    /// Neuron angle around the body, degrees (steps of 5).
    NeuronAngle,
    /// Number of realizations (steps ×2).
    Realizations,
    /// Channel model (cycles).
    ChannelVariant,
    /// Mesh preset (cycles).
    Preset,
}

/// All fields, in display order.
pub const FIELDS: [Field; 7] = [
    Field::Pressure,
    Field::YoungsModulus,
    Field::BeadRadius,
    Field::NeuronAngle,
    Field::Realizations,
    Field::ChannelVariant,
    Field::Preset,
];

const MODELS: [ChannelModel; 6] = [
    ChannelModel::Symmetric,
    ChannelModel::Directional,
    ChannelModel::Quadratic,
    ChannelModel::TangentialInitial,
    ChannelModel::TangentialAlways,
    ChannelModel::MeanField,
];

const PRESETS: [MeshPreset; 3] = [MeshPreset::Fast, MeshPreset::Standard, MeshPreset::Fine];

/// The kebab-case name of a channel model, as in scene files.
pub fn model_name(m: ChannelModel) -> &'static str {
    match m {
        ChannelModel::Symmetric => "symmetric",
        ChannelModel::Directional => "directional",
        ChannelModel::Quadratic => "quadratic",
        ChannelModel::TangentialInitial => "tangential-initial",
        ChannelModel::TangentialAlways => "tangential-always",
        ChannelModel::MeanField => "mean-field",
    }
}

fn cycle<T: Copy + PartialEq>(list: &[T], current: T, up: bool) -> T {
    let i = list.iter().position(|x| *x == current).unwrap_or(0);
    let n = list.len();
    list[if up { (i + 1) % n } else { (i + n - 1) % n }]
}

impl Field {
    /// Label with unit.
    pub fn label(self) -> &'static str {
        match self {
            Field::Pressure => "pressure (kPa)",
            Field::YoungsModulus => "Young's modulus E (MPa)",
            Field::BeadRadius => "bead radius (µm)",
            Field::NeuronAngle => "neuron angle (°)",
            Field::Realizations => "realizations",
            Field::ChannelVariant => "channel model",
            Field::Preset => "mesh preset",
        }
    }

    /// The field's value in `scene`, as text.
    pub fn value(self, scene: &Scene) -> String {
        match self {
            Field::Pressure => format!("{}", scene.mechanics.pressure_kpa),
            Field::YoungsModulus => format!("{}", scene.mechanics.youngs_modulus_mpa),
            Field::BeadRadius => format!("{}", scene.mechanics.bead_radius_um),
            Field::NeuronAngle => format!("{}", scene.neuron.angle_deg),
            Field::Realizations => format!("{}", scene.channels.realizations),
            Field::ChannelVariant => model_name(scene.channels.model).to_string(),
            Field::Preset => scene.mechanics.preset.to_string(),
        }
    }

    /// Steps the field up or down, clamped to the range scene validation accepts.
    pub fn step(self, scene: &mut Scene, up: bool) {
        let mul = |v: f64, lo: f64, hi: f64| (if up { v * 2.0 } else { v / 2.0 }).clamp(lo, hi);
        let add = |v: f64, d: f64, lo: f64, hi: f64| (if up { v + d } else { v - d }).clamp(lo, hi);
        let m = &mut scene.mechanics;
        match self {
            Field::Pressure => m.pressure_kpa = mul(m.pressure_kpa.max(0.01), 0.01, 160.0),
            Field::YoungsModulus => m.youngs_modulus_mpa = mul(m.youngs_modulus_mpa, 1e-3, 1e3),
            Field::BeadRadius => m.bead_radius_um = add(m.bead_radius_um, 1.0, 1.0, 50.0),
            Field::NeuronAngle => {
                scene.neuron.angle_deg = add(scene.neuron.angle_deg, 5.0, -180.0, 180.0)
            }
            Field::Realizations => {
                let r = scene.channels.realizations as f64;
                scene.channels.realizations = mul(r, 1.0, 4096.0).round() as usize;
            }
            Field::ChannelVariant => {
                scene.channels.model = cycle(&MODELS, scene.channels.model, up);
            }
            Field::Preset => m.preset = cycle(&PRESETS, m.preset, up),
        }
    }
}

/// State of the open editor.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneEditor {
    /// Draft of scene A.
    pub draft_a: Scene,
    /// Draft of scene B (the comparison scene).
    pub draft_b: Scene,
    /// True while editing scene B.
    pub editing_b: bool,
    /// Index into [`FIELDS`].
    pub selected: usize,
    /// Validation message of the last failed apply.
    pub error: Option<String>,
}

impl SceneEditor {
    /// An editor over copies of the two scenes.
    pub fn new(a: &Scene, b: &Scene) -> Self {
        SceneEditor {
            draft_a: a.clone(),
            draft_b: b.clone(),
            editing_b: false,
            selected: 0,
            error: None,
        }
    }

    /// The draft being edited.
    pub fn draft_mut(&mut self) -> &mut Scene {
        if self.editing_b {
            &mut self.draft_b
        } else {
            &mut self.draft_a
        }
    }

    /// The draft being edited.
    pub fn draft(&self) -> &Scene {
        if self.editing_b {
            &self.draft_b
        } else {
            &self.draft_a
        }
    }

    /// Steps the selected field.
    pub fn step(&mut self, up: bool) {
        let f = FIELDS[self.selected];
        f.step(self.draft_mut(), up);
        self.error = None;
    }

    /// Moves the selection.
    pub fn select(&mut self, down: bool) {
        let n = FIELDS.len();
        self.selected = if down {
            (self.selected + 1) % n
        } else {
            (self.selected + n - 1) % n
        };
    }
}

/// A soft worm to compare with: the paper's pooled soft-worm pressure (1.6 kPa).
pub fn soft_worm(base: &Scene) -> Scene {
    let mut s = base.clone();
    s.mechanics.pressure_kpa = 1.6;
    s
}

/// One line describing a scene's editable parameters.
pub fn summary(scene: &Scene) -> String {
    format!(
        "p {} kPa · E {} MPa · Rb {} µm · θ {}° · N {} · {} · {}",
        scene.mechanics.pressure_kpa,
        scene.mechanics.youngs_modulus_mpa,
        scene.mechanics.bead_radius_um,
        scene.neuron.angle_deg,
        scene.channels.realizations,
        model_name(scene.channels.model),
        scene.mechanics.preset,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_stay_valid() {
        let mut s = Scene::default();
        for f in FIELDS {
            for _ in 0..40 {
                f.step(&mut s, true);
                s.validate("<test>").unwrap();
            }
            for _ in 0..80 {
                f.step(&mut s, false);
                s.validate("<test>").unwrap();
            }
        }
    }

    #[test]
    fn pressure_doubles_and_models_cycle() {
        let mut s = Scene::default();
        Field::Pressure.step(&mut s, false);
        assert_eq!(s.mechanics.pressure_kpa, 20.0);
        Field::ChannelVariant.step(&mut s, false);
        assert_eq!(s.channels.model, ChannelModel::MeanField);
        Field::ChannelVariant.step(&mut s, true);
        assert_eq!(s.channels.model, ChannelModel::Symmetric);
    }
}
