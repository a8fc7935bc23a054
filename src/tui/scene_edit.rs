//! The scene editor popup: the few scene parameters a person changes at the rig.
//!
//! It edits drafts of scene A (and the comparison scene B); nothing changes until the
//! draft is applied, which validates it like a scene file and starts a recomputation.
//! A field changes three ways: a step (←/→: pressure and Young's modulus on the 1-2-5
//! grid, bead radius ±1 µm, angle ±5°, realizations ×2, the two lists cycle), a typed
//! value (digits and `.`, Enter sets it; checked against the range scene files accept),
//! or one of the paper's [`PRESETS`] (the stiff worm, 40 kPa; the soft worm, 1.6 kPa).

use crate::scene::{ChannelModel, MeshPreset, Scene};

/// One editable field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Field {
    /// Internal pressure, kPa (steps on the 1-2-5 grid).
    Pressure,
    /// Young's modulus, MPa (steps on the 1-2-5 grid).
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

const MESHES: [MeshPreset; 3] = [MeshPreset::Fast, MeshPreset::Standard, MeshPreset::Fine];

/// One of the paper's scenes, one key away in the editor: it sets the body wall's
/// pressure and Young's modulus and keeps every other field of the draft.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WormPreset {
    /// Name shown in the editor.
    pub name: &'static str,
    /// Internal pressure, kPa.
    pub pressure_kpa: f64,
    /// Young's modulus of the shell, MPa.
    pub youngs_modulus_mpa: f64,
}

/// The paper's worms (MODEL.md section 1; Sanzeni et al. 2019, Fig 2 and Fig 5): the
/// stiff worm, E = 4 MPa and p = 40 kPa (the default scene), and the soft worm at the
/// pooled soft-worm pressure of 1.6 kPa on the same shell.
pub const PRESETS: [WormPreset; 2] = [
    WormPreset {
        name: "stiff worm",
        pressure_kpa: 40.0,
        youngs_modulus_mpa: 4.0,
    },
    WormPreset {
        name: "soft worm",
        pressure_kpa: 1.6,
        youngs_modulus_mpa: 4.0,
    },
];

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

/// `m · 10^e`, computed so that grid values print as written (`2 / 100` is the double
/// nearest 0.02, `2 · 0.01` is not).
fn grid_value(m: f64, e: i32) -> f64 {
    if e >= 0 {
        m * 10f64.powi(e)
    } else {
        m / 10f64.powi(-e)
    }
}

/// The next value of the 1-2-5 grid (…, 0.5, 1, 2, 5, 10, 20, …) above `v` (`up`) or
/// below it, clamped to `[lo, hi]`. A value between grid points goes to the neighbouring
/// grid point (40 → 50 up, 40 → 20 down). With `lo` zero the grid stops at 0.01 and
/// the step below it is zero; zero steps up to 0.01.
pub fn step_125(v: f64, up: bool, lo: f64, hi: f64) -> f64 {
    let floor = if lo > 0.0 { lo } else { 0.01 };
    if v <= 0.0 || !v.is_finite() {
        return if up { floor.min(hi) } else { lo };
    }
    let e = v.log10().floor() as i32;
    let mut grid: Vec<f64> = (e - 1..=e + 1)
        .flat_map(|e| [1.0, 2.0, 5.0].map(|m| grid_value(m, e)))
        .collect();
    grid.sort_by(f64::total_cmp);
    let tol = 1e-9 * v;
    let next = if up {
        grid.into_iter().find(|g| *g > v + tol)
    } else {
        grid.into_iter().rev().find(|g| *g < v - tol)
    };
    match next {
        Some(g) if !up && g < floor => lo,
        Some(g) => g.clamp(lo, hi),
        None => v.clamp(lo, hi),
    }
}

/// Wraps an angle into (−180°, 180°]: 330° is −30°, the same line on the body.
fn wrap_deg(a: f64) -> f64 {
    let w = a.rem_euclid(360.0);
    if w > 180.0 { w - 360.0 } else { w }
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

    /// The range a typed or stepped value must lie in (the one scene files accept), or
    /// `None` for the fields chosen from a list.
    pub fn range(self) -> Option<(f64, f64)> {
        match self {
            Field::Pressure => Some((0.0, 200.0)),
            Field::YoungsModulus => Some((1e-3, 1e3)),
            Field::BeadRadius => Some((0.5, 50.0)),
            Field::NeuronAngle => Some((-180.0, 180.0)),
            Field::Realizations => Some((1.0, 4096.0)),
            Field::ChannelVariant | Field::Preset => None,
        }
    }

    /// What one step does, for the editor's hint line.
    pub fn step_text(self) -> &'static str {
        match self {
            Field::Pressure | Field::YoungsModulus => "1-2-5 steps",
            Field::BeadRadius => "±1 µm",
            Field::NeuronAngle => "±5°",
            Field::Realizations => "×2 / ÷2",
            Field::ChannelVariant => "six models",
            Field::Preset => "fast / standard / fine",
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
        let add = |v: f64, d: f64, lo: f64, hi: f64| (if up { v + d } else { v - d }).clamp(lo, hi);
        let m = &mut scene.mechanics;
        match self {
            Field::Pressure => m.pressure_kpa = step_125(m.pressure_kpa, up, 0.0, 200.0),
            Field::YoungsModulus => {
                m.youngs_modulus_mpa = step_125(m.youngs_modulus_mpa, up, 1e-3, 1e3)
            }
            Field::BeadRadius => m.bead_radius_um = add(m.bead_radius_um, 1.0, 0.5, 50.0),
            Field::NeuronAngle => {
                scene.neuron.angle_deg = add(scene.neuron.angle_deg, 5.0, -180.0, 180.0)
            }
            Field::Realizations => {
                let r = scene.channels.realizations as f64;
                let r = if up { r * 2.0 } else { r / 2.0 };
                scene.channels.realizations = r.clamp(1.0, 4096.0).round() as usize;
            }
            Field::ChannelVariant => {
                scene.channels.model = cycle(&MODELS, scene.channels.model, up);
            }
            Field::Preset => m.preset = cycle(&MESHES, m.preset, up),
        }
    }

    /// Sets the field to the number typed as `text`: refused (with what is expected) when
    /// it is not a number, outside the field's range, not a whole number of
    /// realizations, or the field is chosen from a list. Angles wrap into (−180°, 180°].
    pub fn set_typed(self, scene: &mut Scene, text: &str) -> Result<(), String> {
        let Some((lo, hi)) = self.range() else {
            return Err(format!("{}: choose with ← / →", self.label()));
        };
        let v: f64 = text
            .trim()
            .parse()
            .ok()
            .filter(|v: &f64| v.is_finite())
            .ok_or_else(|| format!("{}: {text:?} is not a number", self.label()))?;
        let v = if self == Field::NeuronAngle {
            wrap_deg(v)
        } else {
            v
        };
        if !(lo..=hi).contains(&v) {
            return Err(format!("{} = {v}: expected {lo} to {hi}", self.label()));
        }
        let m = &mut scene.mechanics;
        match self {
            Field::Pressure => m.pressure_kpa = v,
            Field::YoungsModulus => m.youngs_modulus_mpa = v,
            Field::BeadRadius => m.bead_radius_um = v,
            Field::NeuronAngle => scene.neuron.angle_deg = v,
            Field::Realizations => {
                if v.fract() != 0.0 {
                    return Err(format!("{} = {v}: expected a whole number", self.label()));
                }
                scene.channels.realizations = v as usize;
            }
            Field::ChannelVariant | Field::Preset => unreachable!("no range"),
        }
        Ok(())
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
    /// The number being typed into the selected field, if any.
    pub typing: Option<String>,
    /// Validation message of the last failed apply or typed value.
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
            typing: None,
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

    /// The selected field.
    pub fn field(&self) -> Field {
        FIELDS[self.selected]
    }

    /// Steps the selected field (dropping a half-typed value).
    pub fn step(&mut self, up: bool) {
        self.typing = None;
        let f = self.field();
        f.step(self.draft_mut(), up);
        self.error = None;
    }

    /// Moves the selection (dropping a half-typed value).
    pub fn select(&mut self, down: bool) {
        self.typing = None;
        let n = FIELDS.len();
        self.selected = if down {
            (self.selected + 1) % n
        } else {
            (self.selected + n - 1) % n
        };
    }

    /// Switches between the drafts of scene A and scene B.
    pub fn switch_scene(&mut self) {
        self.typing = None;
        self.editing_b = !self.editing_b;
    }

    /// Takes a typed character: digits and `.` build a number for the selected field
    /// (at most 16 characters); anything else is ignored.
    pub fn type_char(&mut self, c: char) {
        if !(c.is_ascii_digit() || c == '.') {
            return;
        }
        if self.field().range().is_none() {
            self.error = Some(format!("{}: choose with ← / →", self.field().label()));
            return;
        }
        let t = self.typing.get_or_insert_with(String::new);
        if t.len() < 16 {
            t.push(c);
        }
        self.error = None;
    }

    /// Deletes the last typed character (the whole entry when it empties).
    pub fn backspace(&mut self) {
        if let Some(t) = &mut self.typing {
            t.pop();
            if t.is_empty() {
                self.typing = None;
            }
        }
    }

    /// Drops the typed value; true when there was one.
    pub fn cancel_typing(&mut self) -> bool {
        self.typing.take().is_some()
    }

    /// Sets the selected field to the typed value. `Ok(true)`: a value was set;
    /// `Ok(false)`: nothing was typed; `Err`: refused (the message is also kept in
    /// [`SceneEditor::error`], the typed text stays for correcting).
    pub fn commit_typed(&mut self) -> Result<bool, String> {
        let Some(text) = self.typing.clone() else {
            return Ok(false);
        };
        let f = self.field();
        match f.set_typed(self.draft_mut(), &text) {
            Ok(()) => {
                self.typing = None;
                self.error = None;
                Ok(true)
            }
            Err(e) => {
                self.error = Some(e.clone());
                Err(e)
            }
        }
    }

    /// Applies preset `i` of [`PRESETS`] to the draft being edited.
    pub fn preset(&mut self, i: usize) {
        let Some(p) = PRESETS.get(i) else { return };
        self.typing = None;
        let m = &mut self.draft_mut().mechanics;
        m.pressure_kpa = p.pressure_kpa;
        m.youngs_modulus_mpa = p.youngs_modulus_mpa;
        self.error = None;
    }
}

/// A soft worm to compare with: the paper's pooled soft-worm pressure (1.6 kPa).
pub fn soft_worm(base: &Scene) -> Scene {
    let mut s = base.clone();
    s.mechanics.pressure_kpa = PRESETS[1].pressure_kpa;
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

    fn typed(ed: &mut SceneEditor, text: &str) -> Result<bool, String> {
        for c in text.chars() {
            ed.type_char(c);
        }
        ed.commit_typed()
    }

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
    fn pressure_steps_on_the_125_grid() {
        let mut s = Scene::default();
        let mut down = Vec::new();
        for _ in 0..5 {
            Field::Pressure.step(&mut s, false);
            down.push(s.mechanics.pressure_kpa);
        }
        assert_eq!(down, [20.0, 10.0, 5.0, 2.0, 1.0]);
        let mut up = Vec::new();
        for _ in 0..6 {
            Field::Pressure.step(&mut s, true);
            up.push(s.mechanics.pressure_kpa);
        }
        assert_eq!(up, [2.0, 5.0, 10.0, 20.0, 50.0, 100.0]);
        // Off-grid values go to their neighbours; the top is the scene files' limit.
        s.mechanics.pressure_kpa = 1.6;
        Field::Pressure.step(&mut s, true);
        assert_eq!(s.mechanics.pressure_kpa, 2.0);
        s.mechanics.pressure_kpa = 1.6;
        Field::Pressure.step(&mut s, false);
        assert_eq!(s.mechanics.pressure_kpa, 1.0);
        s.mechanics.pressure_kpa = 150.0;
        Field::Pressure.step(&mut s, true);
        assert_eq!(s.mechanics.pressure_kpa, 200.0);
        Field::Pressure.step(&mut s, true);
        assert_eq!(s.mechanics.pressure_kpa, 200.0);
        // Small values print as written: 0.02, not 0.020000000000000004.
        s.mechanics.pressure_kpa = 0.05;
        Field::Pressure.step(&mut s, false);
        assert_eq!(Field::Pressure.value(&s), "0.02");
        // Zero (accepted by scene files) steps up to the grid's first value and back.
        s.mechanics.pressure_kpa = 0.0;
        Field::Pressure.step(&mut s, true);
        assert_eq!(s.mechanics.pressure_kpa, 0.01);
        Field::Pressure.step(&mut s, false);
        assert_eq!(s.mechanics.pressure_kpa, 0.0);
        // Young's modulus stops at its own floor, 0.001 MPa.
        s.mechanics.youngs_modulus_mpa = 0.002;
        Field::YoungsModulus.step(&mut s, false);
        Field::YoungsModulus.step(&mut s, false);
        assert_eq!(s.mechanics.youngs_modulus_mpa, 0.001);
    }

    #[test]
    fn other_fields_step_by_their_own_amounts() {
        let mut s = Scene::default();
        Field::YoungsModulus.step(&mut s, true);
        assert_eq!(s.mechanics.youngs_modulus_mpa, 5.0);
        Field::BeadRadius.step(&mut s, false);
        assert_eq!(s.mechanics.bead_radius_um, 9.0);
        Field::NeuronAngle.step(&mut s, false);
        assert_eq!(s.neuron.angle_deg, -5.0);
        Field::Realizations.step(&mut s, true);
        assert_eq!(s.channels.realizations, 128);
        Field::ChannelVariant.step(&mut s, false);
        assert_eq!(s.channels.model, ChannelModel::MeanField);
        Field::ChannelVariant.step(&mut s, true);
        assert_eq!(s.channels.model, ChannelModel::Symmetric);
        Field::Preset.step(&mut s, false);
        assert_eq!(s.mechanics.preset, MeshPreset::Fast);
    }

    #[test]
    fn typing_reaches_the_soft_and_the_stiff_worm() {
        let mut ed = SceneEditor::new(&Scene::default(), &Scene::default());
        assert_eq!(ed.field(), Field::Pressure);
        assert_eq!(typed(&mut ed, "1.6"), Ok(true));
        assert_eq!(ed.draft_a.mechanics.pressure_kpa, 1.6);
        assert_eq!(typed(&mut ed, "40"), Ok(true));
        assert_eq!(ed.draft_a.mechanics.pressure_kpa, 40.0);
        // A typo corrected with backspace.
        for c in "3.5".chars() {
            ed.type_char(c);
        }
        ed.backspace();
        ed.backspace();
        assert_eq!(ed.typing.as_deref(), Some("3"));
        assert_eq!(ed.commit_typed(), Ok(true));
        assert_eq!(ed.draft_a.mechanics.pressure_kpa, 3.0);
        // Nothing typed: nothing set.
        assert_eq!(ed.commit_typed(), Ok(false));
        // Scene B has its own draft.
        ed.switch_scene();
        assert_eq!(typed(&mut ed, "0.4"), Ok(true));
        assert_eq!(ed.draft_b.mechanics.pressure_kpa, 0.4);
        assert_eq!(ed.draft_a.mechanics.pressure_kpa, 3.0);
    }

    #[test]
    fn typed_values_are_checked_against_the_scene_file_ranges() {
        let mut ed = SceneEditor::new(&Scene::default(), &Scene::default());
        let err = typed(&mut ed, "250").unwrap_err();
        assert!(
            err.contains("pressure (kPa) = 250: expected 0 to 200"),
            "{err}"
        );
        assert_eq!(ed.draft_a.mechanics.pressure_kpa, 40.0);
        assert_eq!(ed.error.as_deref(), Some(err.as_str()));
        // The refused text stays for correcting.
        assert_eq!(ed.typing.as_deref(), Some("250"));
        assert!(ed.cancel_typing());
        let err = typed(&mut ed, "1.2.3").unwrap_err();
        assert!(err.contains("not a number"), "{err}");
        ed.cancel_typing();
        // Realizations are whole; the angle wraps (330° is −30°).
        ed.selected = FIELDS
            .iter()
            .position(|f| *f == Field::Realizations)
            .unwrap();
        assert!(typed(&mut ed, "2.5").unwrap_err().contains("whole number"));
        ed.cancel_typing();
        assert_eq!(typed(&mut ed, "16"), Ok(true));
        assert_eq!(ed.draft_a.channels.realizations, 16);
        ed.selected = FIELDS
            .iter()
            .position(|f| *f == Field::NeuronAngle)
            .unwrap();
        assert_eq!(typed(&mut ed, "330"), Ok(true));
        assert_eq!(ed.draft_a.neuron.angle_deg, -30.0);
        // A list field takes no digits.
        ed.selected = FIELDS.iter().position(|f| *f == Field::Preset).unwrap();
        ed.type_char('1');
        assert_eq!(ed.typing, None);
        assert!(ed.error.as_deref().unwrap().contains("choose with"));
        ed.draft_a.validate("<test>").unwrap();
    }

    #[test]
    fn presets_set_the_papers_worms_and_keep_the_rest() {
        let mut base = Scene::default();
        base.mechanics.bead_radius_um = 5.0;
        base.mechanics.youngs_modulus_mpa = 2.0;
        let mut ed = SceneEditor::new(&base, &base);
        ed.preset(1);
        assert_eq!(ed.draft_a.mechanics.pressure_kpa, 1.6);
        assert_eq!(ed.draft_a.mechanics.youngs_modulus_mpa, 4.0);
        assert_eq!(ed.draft_a.mechanics.bead_radius_um, 5.0);
        ed.preset(0);
        // The stiff worm is the default scene's mechanics (an empty scene file).
        let stiff = Scene::from_toml_str("", "<empty>").unwrap();
        assert_eq!(
            ed.draft_a.mechanics.pressure_kpa,
            stiff.mechanics.pressure_kpa
        );
        assert_eq!(
            ed.draft_a.mechanics.youngs_modulus_mpa,
            stiff.mechanics.youngs_modulus_mpa
        );
        assert_eq!(soft_worm(&base).mechanics.pressure_kpa, 1.6);
    }
}
