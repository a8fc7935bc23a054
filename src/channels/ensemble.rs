//! The ensemble: N realizations of the population stepped in parallel, and what is
//! summed over channels (Eq 11, Appendix 10).
//!
//! Over 800 lines: set-up (`build`, `tabulate`, `mean_field`) and stepping (`Realization`)
//! are one file while the channel speed work changes both; they are the seam to split along.
//!
//! Skipping what is not needed:
//! * each channel's carried filament γ(w0) is tabulated once on a uniform depth grid
//!   covering only the deepest depth asked for (the deformation at a channel depends on
//!   the current depth only), so a step costs a table lookup, not a field interpolation;
//! * channels whose γ does not change over that depth range (beyond the library's patch,
//!   or changing by less than [`EnsembleOptions::reach_tolerance`]) are never stepped:
//!   they stay adapted at rest, and their share of the current (and variance) is a
//!   constant added in closed form;
//! * the channel-noise variance is only summed when asked for;
//! * a still channel whose G has relaxed close enough to g0 goes dormant: it is summed
//!   in closed form with its remaining relaxation (see [`super::relaxing`]), within a
//!   derived error bound per channel; a dormant channel skips every sample whose depth
//!   node equals the previous sample's (its γ cannot have moved), so holds are free;
//! * with [`EnsembleOptions::error_budget_pa`] > 0, the reach and dormancy criteria are
//!   tied to the error of the mean current in pA instead of fixed tolerances in γ and G
//!   (docs/channels.md, "Skipping rules").
//!
//! Results do not depend on the thread count or on how samples are split into blocks:
//! each realization is stepped by one thread in a fixed channel order, and realizations
//! are combined by the caller in index order.

use std::sync::Arc;

use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;

use super::chain::ChainState;
use super::frame::{carried_filament, channel_frame, neurite_frame};
use super::gating::GatingParams;
use super::population::{self, Channel, PopulationError};
use super::relaxing::{DORMANCY_ORDER, RelaxingRest};
use super::rest::{RestModel, RestSensitivity};
use super::stepping::{ChainMode, ChannelState, StepConfig};
use super::variants::{GateRule, keep_tangential};
use crate::mechanics::DeformationLibrary;
use crate::scene::{ChannelModel, ChannelScene, Scene};

/// Choices of the ensemble that are not part of the scene.
#[derive(Debug, Clone, PartialEq)]
pub struct EnsembleOptions {
    /// Number of realizations (overrides the scene's when set).
    pub realizations: Option<usize>,
    /// Seed (overrides the scene's when set).
    pub seed: Option<u64>,
    /// Index of the first realization drawn: the ensemble holds realizations
    /// `first_realization ..first_realization + realizations` of the scene's seed, so one
    /// realization of a larger ensemble can be stepped alone (what a fit per realization
    /// does). 0 by default.
    pub first_realization: u64,
    /// Deepest depth the stimulus will reach, µm; the depth tables stop there
    /// (clamped to the library's deepest depth). `None`: the library's deepest depth.
    pub max_depth_um: Option<f64>,
    /// Spacing of each channel's γ(w0) table, µm.
    pub depth_step_um: f64,
    /// A channel whose γ changes by less than this (filament lengths, max norm) over the
    /// depth range is treated as never reached; a negative value steps every channel.
    pub reach_tolerance: f64,
    /// Target local error per sample step once G moves fast (see [`StepConfig`]).
    pub max_local_error: f64,
    /// Most sub-steps per sample.
    pub max_substeps: usize,
    /// How the one-step chain propagator is computed.
    pub chain_mode: ChainMode,
    /// A channel whose filament holds still joins the closed-form aggregate of dormant
    /// channels (see [`super::relaxing`]) once the derived bound on the error this makes
    /// in its mean current is at most this, pA (per unit weight); negative: never.
    pub dormancy_error_pa: f64,
    /// Error budget of the skipping rules, pA of one realization's mean current; 0 (the
    /// default) keeps them exact to the tolerances above. When positive, half of it goes
    /// to channels the stimulus barely reaches (never stepped when their |G − g0| can
    /// never exceed what their share allows) and half to dormancy (a still channel joins
    /// the resting aggregate once its relaxing |G − g0| is within its share); the shares
    /// come from the first-order bounds of [`super::rest::RestSensitivity`]. See
    /// docs/channels.md for the errors measured.
    pub error_budget_pa: f64,
}

impl EnsembleOptions {
    /// The fast settings used by live mode and the benchmarks: an error budget of
    /// [`FAST_ERROR_BUDGET_PA`], the tabulated chain propagator, and a local error target
    /// of [`FAST_MAX_LOCAL_ERROR`] (fewer sub-steps at fast edges).
    pub fn fast() -> EnsembleOptions {
        EnsembleOptions {
            error_budget_pa: FAST_ERROR_BUDGET_PA,
            chain_mode: ChainMode::Tabulated,
            max_local_error: FAST_MAX_LOCAL_ERROR,
            ..EnsembleOptions::default()
        }
    }
}

/// Default [`EnsembleOptions::dormancy_error_pa`]: 1e-10 pA per channel, ten times below
/// the bound of the earlier rule (|G − g0| ≤ 1e-8 with the resting chain, ≈ 1.3e-9 pA).
pub const DEFAULT_DORMANCY_ERROR_PA: f64 = 1e-10;

/// Error budget of [`EnsembleOptions::fast`], pA per realization.
pub const FAST_ERROR_BUDGET_PA: f64 = 0.01;

/// Local error target per sample step of [`EnsembleOptions::fast`] (probabilities).
pub const FAST_MAX_LOCAL_ERROR: f64 = 1e-6;

impl Default for EnsembleOptions {
    fn default() -> Self {
        EnsembleOptions {
            realizations: None,
            seed: None,
            first_realization: 0,
            max_depth_um: None,
            depth_step_um: 0.1,
            reach_tolerance: 1e-9,
            max_local_error: super::stepping::DEFAULT_MAX_LOCAL_ERROR,
            max_substeps: 512,
            chain_mode: ChainMode::Exact,
            dormancy_error_pa: DEFAULT_DORMANCY_ERROR_PA,
            error_budget_pa: 0.0,
        }
    }
}

/// Why an ensemble could not be set up.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EnsembleError {
    /// A population could not be drawn.
    #[error("realization {index}: {source}")]
    Population {
        /// The realization.
        index: usize,
        /// What went wrong.
        source: PopulationError,
    },
    /// [`Ensemble::retuned`] was asked to change what the populations were drawn with.
    #[error(
        "retuning changes {what}: the populations and depth tables were drawn with another value; build a new ensemble"
    )]
    PopulationChanged {
        /// Which setting.
        what: &'static str,
    },
    /// An option is out of range.
    #[error("{name} = {value}: {expected}")]
    BadOption {
        /// The option.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What was expected.
        expected: &'static str,
    },
}

/// One realization: its channels, the tables and state of those the stimulus reaches.
#[derive(Debug, Clone)]
pub struct Realization {
    /// All channels, in order along the neurite.
    pub channels: Vec<Channel>,
    /// Indices into `channels` of the reached channels, ascending.
    pub reached: Vec<usize>,
    /// Weight of each reached channel (1, or the effective count of the mean-field model).
    weights: Vec<f64>,
    /// The realization's channels and depth tables, shared with every retuning.
    geometry: Arc<Geometry>,
    /// Index of each reached channel's table among the geometry's candidates.
    table_index: Vec<usize>,
    /// Preferred directions of the reached channels.
    dirs: Vec<[f64; 2]>,
    /// Dynamic state of the reached channels.
    states: Vec<ChannelState>,
    /// Current of the channels never reached, pA (constant).
    rest_current_pa: f64,
    /// Current variance of the channels never reached, pA² (constant).
    rest_variance_pa2: f64,
    /// Dormancy record of each reached channel (see [`super::relaxing`]).
    dormant: Vec<Option<Dormant>>,
    /// Largest |P_o − P_o at rest| each reached channel has shown at a sample so far.
    open_change: Vec<f64>,
    /// Summed state Σ w X of the dormant channels (moments of [`RelaxingRest`]).
    agg: Vec<f64>,
    /// Summed weight of the dormant channels.
    agg_weight: f64,
    /// Global index of the next sample.
    samples: u64,
    /// Number of channel-steps taken so far (chain propagators, sub-steps included).
    pub propagators: u64,
    /// Number of sample steps taken so far (one per active channel and sample, however
    /// many sub-steps it needed).
    pub active_steps: u64,
    /// Largest |G − g0| at which a still channel goes dormant (negative: never).
    dormancy_g: f64,
}

/// A channel handed to the resting aggregate.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Dormant {
    /// Global sample index at which it went dormant.
    since: u64,
    /// Its deviation from the resting equilibrium then.
    delta: [f64; 2],
    /// Its offset G − g0 then.
    eps: f64,
    /// Its elongation then.
    x: [f64; 3],
}

/// Per-realization output of one block.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RealizationBlock {
    /// Mean current of the realization at each sample, pA.
    pub current_pa: Vec<f64>,
    /// Channel-noise variance at each sample, pA² (empty unless asked for).
    pub variance_pa2: Vec<f64>,
}

/// The ensemble of realizations for one scene and sample rate.
#[derive(Debug, Clone)]
pub struct Ensemble {
    config: StepConfig,
    realizations: Vec<Realization>,
    n_nodes: usize,
    depth_step_um: f64,
    max_depth_um: f64,
    i_open_pa: f64,
    i_sub_pa: f64,
    started: bool,
    model: ChannelModel,
    rest: RestModel,
    relax: RelaxingRest,
    /// Table node of the last sample pushed (a sample at the same node moves no filament).
    last_node: Option<(usize, f64)>,
    /// Realizations stepped: the first `active` (all unless a live session sheds load,
    /// [`Ensemble::set_active_realizations`]); the others hold their state.
    active: usize,
    /// Realizations set aside and brought back since their last step: at their next
    /// sample they compare the depth with the one they last saw, not the ensemble's.
    resumed: Vec<bool>,
    /// What a retuning rebuilds from: the channel section and options it was built with.
    built: Built,
}

/// What an ensemble was built with, for [`Ensemble::retuned`].
#[derive(Debug, Clone)]
struct Built {
    channels: ChannelScene,
    options: EnsembleOptions,
    sample_rate_hz: f64,
}

/// The part of a realization that does not depend on the gating parameters: its channels,
/// and the depth tables of those whose filament the deformation moves at all (beyond
/// [`EnsembleOptions::reach_tolerance`]) — the candidates of the reach rule. Built once
/// per population and shared by every retuning.
#[derive(Debug)]
struct Geometry {
    channels: Vec<Channel>,
    /// Weight of each channel (1, or the effective count of the mean-field model).
    weight: f64,
    /// Channels summed at rest besides `channels` (the mean-field model's others).
    others_at_rest: Option<f64>,
    /// Indices into `channels` of the candidates, ascending.
    candidates: Vec<usize>,
    /// The candidates' γ tables, `candidates.len() × n_nodes`.
    tables: Vec<[f64; 3]>,
}

impl Ensemble {
    /// Draws the populations and tabulates the reached channels.
    pub fn new(
        scene: &Scene,
        library: &DeformationLibrary,
        sample_rate_hz: f64,
        options: &EnsembleOptions,
    ) -> Result<Ensemble, EnsembleError> {
        let bad = |name, value, expected| {
            Err(EnsembleError::BadOption {
                name,
                value,
                expected,
            })
        };
        if !(sample_rate_hz.is_finite() && sample_rate_hz > 0.0 && sample_rate_hz <= 1e7) {
            return bad(
                "sample_rate_hz",
                sample_rate_hz,
                "expected 0 < sample_rate_hz ≤ 1e7",
            );
        }
        if !(options.depth_step_um.is_finite() && options.depth_step_um >= 1e-4) {
            return bad("depth_step_um", options.depth_step_um, "expected ≥ 1e-4 µm");
        }
        if !(options.error_budget_pa.is_finite() && options.error_budget_pa >= 0.0) {
            return bad(
                "error_budget_pa",
                options.error_budget_pa,
                "expected a finite budget ≥ 0 pA",
            );
        }
        if !(options.max_local_error.is_finite() && options.max_local_error > 0.0) {
            return bad("max_local_error", options.max_local_error, "expected > 0");
        }
        let c = &scene.channels;
        let realizations = options.realizations.unwrap_or(c.realizations);
        if !(1..=4096).contains(&realizations) {
            return bad(
                "realizations",
                realizations as f64,
                "expected 1 ≤ realizations ≤ 4096",
            );
        }
        let mut scene = scene.clone();
        if let Some(seed) = options.seed {
            scene.channels.seed = seed;
        }
        let c = &scene.channels;
        // The table's nodes are whole multiples of the depth step from 0: the library's
        // depths (multiples of its own step) are then nodes too, and γ(w0), which follows
        // the library piecewise between its depths, is represented exactly at its kinks.
        // A range ending between multiples (a sweep's deepest sample, 1.00027 µm after the
        // rig filter's overshoot) would stretch the spacing and cut the kinks: 0.08 pA on a
        // 1 µm step (docs/VALIDATION.md). So the range is rounded up to a multiple.
        let requested = options
            .max_depth_um
            .unwrap_or(f64::INFINITY)
            .min(library.max_depth_um())
            .max(0.0);
        let step = options.depth_step_um;
        let max_depth_um = if step.is_finite() && step > 0.0 {
            // 1e-9 absorbs a range that is a multiple up to rounding (10.2 / 0.1).
            ((requested / step - 1e-9).ceil() * step)
                .min(library.max_depth_um())
                .max(requested)
        } else {
            requested
        };
        let n_nodes = ((max_depth_um / options.depth_step_um).ceil() as usize).max(1) + 1;
        if n_nodes > 100_000 {
            return bad(
                "depth_step_um",
                options.depth_step_um,
                "too fine for the depth range",
            );
        }
        let depth_step_um = if max_depth_um > 0.0 {
            max_depth_um / (n_nodes - 1) as f64
        } else {
            1.0
        };
        let layout = Layout {
            n_nodes,
            depth_step_um,
            max_depth_um,
            phi_rad: scene.neuron.angle_deg.to_radians(),
            tolerance: options.reach_tolerance,
            model: c.model,
        };
        let geometries: Vec<Arc<Geometry>> = if c.model == ChannelModel::MeanField {
            vec![Arc::new(mean_field(&scene, library, &layout)?)]
        } else {
            (0..realizations)
                .into_par_iter()
                .map(|k| {
                    let index = options.first_realization.saturating_add(k as u64);
                    let channels = population::draw(&scene, index).map_err(|source| {
                        EnsembleError::Population {
                            index: index as usize,
                            source,
                        }
                    })?;
                    Ok(Arc::new(tabulate(channels, 1.0, None, library, &layout)))
                })
                .collect::<Result<_, EnsembleError>>()?
        };
        Ok(Ensemble::assemble(
            &scene.channels,
            options,
            sample_rate_hz,
            &layout,
            &geometries,
        ))
    }

    /// The same populations and depth tables with the gating parameters, τ and the
    /// single-channel currents of `channels`: equal, bit for bit, to a new ensemble of the
    /// scene with that channel section, without drawing the populations or tabulating the
    /// filaments again (what a fit changes between evaluations). Refused when `channels`
    /// changes what the populations were drawn with (the model, the seed, the
    /// inter-punctum distribution). The new ensemble starts unstepped.
    pub fn retuned(&self, channels: &ChannelScene) -> Result<Ensemble, EnsembleError> {
        let built = &self.built.channels;
        let changed = if channels.model != built.model {
            Some("the channel model")
        } else if self.built.options.seed.is_none() && channels.seed != built.seed {
            Some("the seed")
        } else if channels.ipi_log_mean != built.ipi_log_mean
            || channels.ipi_log_sd != built.ipi_log_sd
            || channels.ipi_max_um != built.ipi_max_um
        {
            Some("the inter-punctum interval distribution")
        } else {
            None
        };
        if let Some(what) = changed {
            return Err(EnsembleError::PopulationChanged { what });
        }
        for (name, value) in [
            ("tau_ms", channels.tau_ms),
            ("r_cs_per_ms", channels.r_cs_per_ms),
            ("r_so_per_ms", channels.r_so_per_ms),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(EnsembleError::BadOption {
                    name,
                    value,
                    expected: "expected a finite value > 0",
                });
            }
        }
        for (name, value) in [
            ("g0", channels.g0),
            ("g1", channels.g1),
            ("g2", channels.g2),
            ("b", channels.b),
            ("d", channels.d),
            ("a", channels.a),
            ("i_open_pa", channels.i_open_pa),
            ("i_sub_ratio", channels.i_sub_ratio),
        ] {
            if !value.is_finite() {
                return Err(EnsembleError::BadOption {
                    name,
                    value,
                    expected: "expected a finite value",
                });
            }
        }
        let mut tuned = channels.clone();
        tuned.seed = built.seed;
        let layout = Layout {
            n_nodes: self.n_nodes,
            depth_step_um: self.depth_step_um,
            max_depth_um: self.max_depth_um,
            phi_rad: 0.0,
            tolerance: self.built.options.reach_tolerance,
            model: built.model,
        };
        let geometries: Vec<Arc<Geometry>> = self
            .realizations
            .iter()
            .map(|r| Arc::clone(&r.geometry))
            .collect();
        Ok(Ensemble::assemble(
            &tuned,
            &self.built.options,
            self.built.sample_rate_hz,
            &layout,
            &geometries,
        ))
    }

    /// Sets up the gating of `channels` on tabulated populations.
    fn assemble(
        c: &ChannelScene,
        options: &EnsembleOptions,
        sample_rate_hz: f64,
        layout: &Layout,
        geometries: &[Arc<Geometry>],
    ) -> Ensemble {
        let params = GatingParams::from_scene(c);
        let rule = GateRule::from_scene(c);
        let config = StepConfig::new(
            1000.0 / sample_rate_hz,
            c.tau_ms,
            rule,
            params,
            options.max_local_error,
            options.max_substeps,
            options.chain_mode,
        );
        let i_open_pa = c.i_open_pa;
        let i_sub_pa = c.i_open_pa * c.i_sub_ratio;
        let rest = RestModel::new(
            &params,
            rule.resting(),
            1000.0 / sample_rate_hz,
            i_open_pa,
            i_sub_pa,
        );
        let sensitivity = rest.sensitivity(&params, c.tau_ms);
        let relax = RelaxingRest::new(
            &params,
            rule.resting(),
            1000.0 / sample_rate_hz,
            c.tau_ms,
            rule.offset_decay(),
            DORMANCY_ORDER,
            sensitivity.mixing_ms,
            i_open_pa,
            i_sub_pa,
        );
        let grid = Grid {
            n_nodes: layout.n_nodes,
            tolerance: layout.tolerance,
            budget_pa: options.error_budget_pa,
            sensitivity,
            dormancy_error_pa: options.dormancy_error_pa,
            relax: &relax,
        };
        let realizations: Vec<Realization> = geometries
            .par_iter()
            .map(|g| build(g, &grid, &config, i_open_pa, i_sub_pa))
            .collect();
        Ensemble {
            config,
            realizations,
            n_nodes: layout.n_nodes,
            depth_step_um: layout.depth_step_um,
            max_depth_um: layout.max_depth_um,
            i_open_pa,
            i_sub_pa,
            started: false,
            model: c.model,
            rest,
            relax,
            last_node: None,
            active: usize::MAX,
            resumed: Vec::new(),
            built: Built {
                channels: c.clone(),
                options: options.clone(),
                sample_rate_hz,
            },
        }
    }

    /// The realizations (for inspection: positions, reached channels).
    pub fn realizations(&self) -> &[Realization] {
        &self.realizations
    }

    /// Realizations stepped by [`Ensemble::step_block`] (all unless set lower).
    pub fn active_realizations(&self) -> usize {
        self.active.min(self.realizations.len())
    }

    /// Steps only the first `n` realizations from now on (at least 1, at most all): what
    /// a live session does to shed load when the machine is busy. The others hold their
    /// state while set aside; brought back, a realization goes on from that state and
    /// takes the depth it meets then as a step from the last depth it saw (so its
    /// dormant channels wake where they should). The stepped realizations are
    /// unaffected: each is stepped on its own, so their currents are the ones the full
    /// ensemble gives.
    pub fn set_active_realizations(&mut self, n: usize) {
        let len = self.realizations.len();
        let n = n.clamp(1, len.max(1));
        let now = self.active_realizations();
        if self.resumed.len() != len {
            self.resumed = vec![false; len];
        }
        if n > now {
            for r in &mut self.resumed[now..n] {
                *r = true;
            }
        }
        self.active = n;
    }

    /// Deepest depth the tables cover, µm; deeper samples are clamped to it.
    pub fn max_depth_um(&self) -> f64 {
        self.max_depth_um
    }

    /// Sample interval, ms.
    pub fn sample_interval_ms(&self) -> f64 {
        self.config.h_ms
    }

    /// The channel model.
    pub fn model(&self) -> ChannelModel {
        self.model
    }

    /// Steps every realization through `depth_um` (one entry per sample) and returns each
    /// realization's current (and variance if `variance`). The very first sample ever
    /// pushed sets the starting state: the model starts adapted at that depth.
    pub fn step_block(&mut self, depth_um: &[f64], variance: bool) -> Vec<RealizationBlock> {
        let nodes: Vec<(usize, f64)> = depth_um.iter().map(|&w| self.node(w)).collect();
        // next_move[s]: the first sample at or after s whose depth node differs from the
        // sample before it (len if none). Between them every γ holds still, so a dormant
        // channel skips straight there: exact, since its γ is a function of the node.
        let mut next_move = vec![nodes.len(); nodes.len()];
        for s in (0..nodes.len()).rev() {
            let prev = if s == 0 {
                self.last_node
            } else {
                Some(nodes[s - 1])
            };
            next_move[s] = if prev == Some(nodes[s]) {
                next_move.get(s + 1).copied().unwrap_or(nodes.len())
            } else {
                s
            };
        }
        if let Some(&last) = nodes.last() {
            self.last_node = Some(last);
        }
        let first = !self.started && !depth_um.is_empty();
        if !depth_um.is_empty() {
            self.started = true;
        }
        let ctx = BlockContext {
            config: &self.config,
            rest: &self.rest,
            relax: &self.relax,
            n_nodes: self.n_nodes,
            nodes: &nodes,
            next_move: &next_move,
            first,
            variance,
            io: self.i_open_pa,
            is: self.i_sub_pa,
        };
        let active = self.active_realizations();
        if !self.resumed.iter().any(|&r| r) {
            return self.realizations[..active]
                .par_iter_mut()
                .map(|r| r.step_block(&ctx))
                .collect();
        }
        // A realization brought back last saw another depth: its first sample counts as
        // a move (the rest of `next_move` depends only on this block's samples).
        let mut moved = next_move.clone();
        if let Some(m) = moved.first_mut() {
            *m = 0;
        }
        let resumed_ctx = BlockContext {
            next_move: &moved,
            ..ctx
        };
        let resumed = &mut self.resumed[..active];
        let out = self.realizations[..active]
            .par_iter_mut()
            .zip(resumed.par_iter())
            .map(|(r, &back)| {
                if back && !depth_um.is_empty() {
                    r.step_block(&resumed_ctx)
                } else {
                    r.step_block(&ctx)
                }
            })
            .collect();
        if !depth_um.is_empty() {
            resumed.iter_mut().for_each(|r| *r = false);
        }
        out
    }

    /// Table node and fraction of depth `w_um` (clamped to [0, max depth]).
    fn node(&self, w_um: f64) -> (usize, f64) {
        let w = if w_um.is_finite() {
            w_um.clamp(0.0, self.max_depth_um)
        } else {
            0.0
        };
        let u = w / self.depth_step_um;
        let i = (u.floor() as usize).min(self.n_nodes.saturating_sub(2));
        (i, (u - i as f64).clamp(0.0, 1.0))
    }

    /// (P_s, P_o) of every channel of realization `index`, in channel order (channels
    /// never reached report their resting state).
    pub fn channel_states(&self, index: usize) -> Vec<ChainState> {
        let Some(r) = self.realizations.get(index) else {
            return Vec::new();
        };
        let rest = ChainState::equilibrium(&self.config.params, self.config.rule.resting());
        let mut out = vec![rest; r.channels.len()];
        for (k, &i) in r.reached.iter().enumerate() {
            let state = match r.dormant[k] {
                Some(d) => {
                    let n = r.samples.saturating_sub(1).saturating_sub(d.since);
                    let x = self.relax.entry(d.eps, d.delta, false);
                    let dev = self.relax.deviation(&self.relax.propagated(n, &x));
                    ChainState {
                        p_sub: self.rest.pi.p_sub + dev[0],
                        p_open: self.rest.pi.p_open + dev[1],
                    }
                }
                None => r.states[k].chain,
            };
            if let Some(slot) = out.get_mut(i) {
                *slot = state;
            }
        }
        out
    }
}

/// The depth grid of the tables and what tabulating needs (independent of the gating).
struct Layout {
    n_nodes: usize,
    depth_step_um: f64,
    max_depth_um: f64,
    phi_rad: f64,
    tolerance: f64,
    model: ChannelModel,
}

/// What setting up the reached channels needs from the gating.
struct Grid<'a> {
    n_nodes: usize,
    tolerance: f64,
    budget_pa: f64,
    sensitivity: RestSensitivity,
    dormancy_error_pa: f64,
    relax: &'a RelaxingRest,
}

/// The largest |G − g0| a channel can see while its carried filament stays within the
/// table's range: every elongation component is γ_k now minus a weighted mean of its past
/// values (Eq 5), so |x_k| ≤ max γ_k − min γ_k over the table.
fn max_free_energy_swing(rule: &GateRule, table: &[[f64; 3]], dir: &[f64; 2]) -> f64 {
    let range = |k: usize| {
        let (lo, hi) = table
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), g| {
                (l.min(g[k]), h.max(g[k]))
            });
        (hi - lo).max(0.0)
    };
    let (r0, r1) = (range(0), range(1));
    match *rule {
        GateRule::Symmetric { g1, .. } => g1.abs() * r0.hypot(r1),
        GateRule::Directional { g2, .. } => g2.abs() * (dir[0].abs() * r0 + dir[1].abs() * r1),
        GateRule::Quadratic { g2, .. } => g2.abs() * (r0 * r0 + r1 * r1),
    }
}

/// γ(w) of one channel on the depth grid.
fn table_of(ch: &Channel, library: &DeformationLibrary, grid: &Layout) -> Vec<[f64; 3]> {
    // W(0) γ0, the filament in the lab frame at rest, once per channel.
    let rest = channel_frame(
        &neurite_frame(&Matrix3::identity(), grid.phi_rad),
        ch.theta_rad,
    ) * Vector3::from(ch.gamma0);
    // F at the library's own depths, once; the library is linear in w0 between them, so
    // F at any table depth is the same blend of this column.
    let column: Vec<Matrix3<f64>> = library
        .w_um
        .iter()
        .map(|&w| library.gradient(w, ch.y_um, grid.phi_rad))
        .collect();
    let last = column.len().saturating_sub(1);
    let mut seg = 0usize;
    (0..grid.n_nodes)
        .map(|j| {
            let w = j as f64 * grid.depth_step_um;
            while seg + 1 < last && library.w_um[seg + 1] <= w {
                seg += 1;
            }
            let f: Matrix3<f64> = if last == 0 {
                column[0]
            } else {
                let (w0, w1) = (library.w_um[seg], library.w_um[seg + 1]);
                let t = ((w - w0) / (w1 - w0)).clamp(0.0, 1.0);
                column[seg] * (1.0 - t) + column[seg + 1] * t
            };
            let w = channel_frame(&neurite_frame(&f, grid.phi_rad), ch.theta_rad);
            let g = w.transpose() * (f * rest);
            let g = [g.x, g.y, g.z];
            if grid.model == ChannelModel::TangentialAlways {
                keep_tangential(g)
            } else {
                g
            }
        })
        .collect()
}

/// Draws nothing and steps nothing: tabulates γ(w0) for every channel of a population
/// whose filament the deformation moves (the candidates of the reach rule).
fn tabulate(
    channels: Vec<Channel>,
    weight: f64,
    others_at_rest: Option<f64>,
    library: &DeformationLibrary,
    layout: &Layout,
) -> Geometry {
    let y_max = library.y_um.last().copied().unwrap_or(0.0);
    let mut candidates = Vec::new();
    let mut tables = Vec::new();
    for (i, ch) in channels.iter().enumerate() {
        // A negative tolerance steps every channel (to check the skipping).
        if ch.y_um.abs() <= y_max || layout.tolerance < 0.0 {
            let t = table_of(ch, library, layout);
            let moves = t
                .iter()
                .any(|g| (0..3).any(|k| (g[k] - t[0][k]).abs() > layout.tolerance));
            if moves {
                candidates.push(i);
                tables.extend_from_slice(&t);
            }
        }
    }
    Geometry {
        channels,
        weight,
        others_at_rest,
        candidates,
        tables,
    }
}

/// Sets up one realization's reached channels, adapted at rest, on its tabulated
/// geometry.
fn build(
    geometry: &Arc<Geometry>,
    grid: &Grid,
    config: &StepConfig,
    io: f64,
    is: f64,
) -> Realization {
    let rest = ChainState::equilibrium(&config.params, config.rule.resting());
    let mut r = Realization {
        channels: geometry.channels.clone(),
        reached: Vec::new(),
        weights: Vec::new(),
        geometry: Arc::clone(geometry),
        table_index: Vec::new(),
        dirs: Vec::new(),
        states: Vec::new(),
        rest_current_pa: 0.0,
        rest_variance_pa2: 0.0,
        dormant: Vec::new(),
        open_change: Vec::new(),
        agg: vec![0.0; grid.relax.dim(true)],
        agg_weight: 0.0,
        samples: 0,
        propagators: 0,
        active_steps: 0,
        dormancy_g: -1.0,
    };
    let w = geometry.weight;
    let n = grid.n_nodes;
    // The error budget: split over the candidates, half to reach, half to dormancy. The
    // reach share in G from the first-order sensitivity, small enough (c ε ≤ 0.01) for
    // the first order to hold within 1 %; the dormancy share through the derived bound
    // of the closed form (no first-order assumption), or the per-channel allowance of
    // the exact default where that is larger.
    let candidates = geometry.candidates.len().max(1) as f64;
    let share_pa = 0.5 * grid.budget_pa / (candidates * w.abs().max(1e-300));
    let reach_g = if grid.budget_pa > 0.0 && grid.tolerance >= 0.0 {
        let cap = 0.01 / grid.sensitivity.max_coefficient.max(1e-300);
        (share_pa / grid.sensitivity.held_pa.max(1e-300)).min(cap) / 1.01
    } else {
        0.0
    };
    r.dormancy_g = if grid.dormancy_error_pa < 0.0 {
        -1.0
    } else {
        let budget_share = if grid.budget_pa > 0.0 && grid.tolerance >= 0.0 {
            share_pa
        } else {
            0.0
        };
        grid.relax
            .offset_for((grid.dormancy_error_pa / w.abs().max(1e-300)).max(budget_share) / 1.01)
    };
    let mut next = 0usize;
    for (i, ch) in geometry.channels.iter().enumerate() {
        let table = if geometry.candidates.get(next) == Some(&i) {
            let k = next;
            next += 1;
            let t = &geometry.tables[k * n..(k + 1) * n];
            (reach_g <= 0.0 || max_free_energy_swing(&config.rule, t, &ch.direction) > reach_g)
                .then_some((k, t))
        } else {
            None
        };
        match table {
            Some((k, t)) => {
                r.reached.push(i);
                r.weights.push(w);
                r.dirs.push(ch.direction);
                r.states.push(ChannelState::adapted(t[0], config));
                r.dormant.push(None);
                r.open_change.push(0.0);
                r.table_index.push(k);
            }
            None => {
                r.rest_current_pa += w * rest.current_pa(io, is);
                r.rest_variance_pa2 += w * rest.current_variance_pa2(io, is);
            }
        }
    }
    if let Some(others) = geometry.others_at_rest {
        r.rest_current_pa += others * rest.current_pa(io, is);
        r.rest_variance_pa2 += others * rest.current_variance_pa2(io, is);
    }
    r
}

/// The mean-field reconstruction (see [`super::variants`]): one axial filament at the
/// bead's centre, weighted by the effective number of channels under the deformation,
/// plus the resting share of all other channels.
fn mean_field(
    scene: &Scene,
    library: &DeformationLibrary,
    layout: &Layout,
) -> Result<Geometry, EnsembleError> {
    // Channel density from realization 0 of the full population.
    let all = population::draw(scene, 0)
        .map_err(|source| EnsembleError::Population { index: 0, source })?;
    let density_per_um = all.len() as f64 / scene.neuron.length_um;
    // Effective length: ∫ s(y) dy / s(0), s the stretch of an axial filament at the
    // deepest depth (trapezoid on the library's y grid, both sides of the bead).
    let axial = |y: f64| Channel {
        y_um: y,
        theta_rad: 0.0,
        gamma0: [0.0, 1.0, 0.0],
        direction: [1.0, 0.0],
    };
    let w = (layout.n_nodes - 1) as f64 * layout.depth_step_um;
    let stretch = |y: f64| {
        let f = library.gradient(w, y, layout.phi_rad);
        let g = carried_filament(&f, layout.phi_rad, 0.0, &Vector3::y());
        (g - Vector3::y()).norm()
    };
    let ys = &library.y_um;
    let mut integral = 0.0;
    for p in ys.windows(2) {
        integral += 0.5 * (stretch(p[0]) + stretch(p[1])) * (p[1] - p[0]);
    }
    let s0 = stretch(0.0);
    let effective = if s0 > 0.0 {
        (2.0 * integral / s0 * density_per_um).min(all.len() as f64)
    } else {
        0.0
    };
    let others = all.len() as f64 - effective;
    Ok(tabulate(
        vec![axial(0.0)],
        effective,
        Some(others),
        library,
        layout,
    ))
}

struct BlockContext<'a> {
    config: &'a StepConfig,
    rest: &'a RestModel,
    relax: &'a RelaxingRest,
    n_nodes: usize,
    nodes: &'a [(usize, f64)],
    next_move: &'a [usize],
    first: bool,
    variance: bool,
    io: f64,
    is: f64,
}

impl Realization {
    /// Channels whose open probability has moved at least `min_open_change` (absolute,
    /// 0.01 = one percentage point) from its resting value at some sample so far, each
    /// counted by its weight (1, or the mean-field model's effective count). Unlike
    /// `reached` (every channel whose filament the deformation moves at all, which is
    /// nearly the same set for a 0.03 µm and a 10 µm step), this depends on how far the
    /// stimulus drove them. Dormant channels are near rest by construction and so
    /// counted by what they showed before going dormant.
    pub fn responding_channels(&self, min_open_change: f64) -> f64 {
        self.open_change
            .iter()
            .zip(&self.weights)
            .filter(|(c, _)| **c >= min_open_change)
            .fold(0.0, |sum, (_, w)| sum + w)
    }

    /// Steps the realization through one block. Channel-major: each reached channel runs
    /// through the block's samples; dormant channels only watch their filament, and
    /// their entries to and exits from the resting aggregate are recorded per sample,
    /// then the aggregate is advanced sample by sample. Per sample, contributions are
    /// summed in channel order, so the result does not depend on how a stimulus is cut
    /// into blocks.
    fn step_block(&mut self, ctx: &BlockContext<'_>) -> RealizationBlock {
        let (config, rest, relax, n_nodes) = (ctx.config, ctx.rest, ctx.relax, ctx.n_nodes);
        let (io, is, variance) = (ctx.io, ctx.is, ctx.variance);
        let len = ctx.nodes.len();
        let s0 = self.samples;
        let mut current = vec![self.rest_current_pa; len];
        let mut var = if variance {
            vec![self.rest_variance_pa2; len]
        } else {
            Vec::new()
        };
        // Changes of the aggregate as they happen: channels joining (+ their state) and
        // leaving (− theirs) at a sample, the change in `changes[offset..offset + dim]`;
        // and the summed weight per sample.
        let dim = relax.dim(variance);
        let mut events: Vec<(usize, usize)> = Vec::new();
        let mut changes: Vec<f64> = Vec::new();
        let mut w_change = vec![0.0f64; len];
        let (mut scratch, mut tmp) = (vec![0.0f64; dim], vec![0.0f64; dim]);
        let g_rest = config.rule.resting();
        let decay = |n: u64| (-(n as f64) * config.h_ms / config.tau_ms).exp();
        let mut used = 0u64;
        let mut active = 0u64;
        let tolerance = self.dormancy_g;
        for k in 0..self.states.len() {
            let ti = self.table_index[k];
            let tab = &self.geometry.tables[ti * n_nodes..(ti + 1) * n_nodes];
            let lookup = |(i, f): (usize, f64)| {
                let (a, b) = (tab[i], tab[(i + 1).min(n_nodes - 1)]);
                [
                    a[0] + f * (b[0] - a[0]),
                    a[1] + f * (b[1] - a[1]),
                    a[2] + f * (b[2] - a[2]),
                ]
            };
            let mut st = self.states[k];
            let mut dorm = self.dormant[k];
            let mut open_change = self.open_change[k];
            let dir = self.dirs[k];
            let wgt = self.weights[k];
            let mut next = 0usize;
            while next < len {
                // A dormant channel only looks at samples where the depth moved.
                let s = if dorm.is_some() {
                    ctx.next_move[next]
                } else {
                    next
                };
                if s >= len {
                    break;
                }
                next = s + 1;
                let g = lookup(ctx.nodes[s]);
                let global = s0 + s as u64;
                if ctx.first && s == 0 {
                    st = ChannelState::adapted(g, config);
                } else {
                    if let Some(d) = dorm {
                        if g == st.gamma {
                            continue;
                        }
                        // Wake: restore the state at the previous sample, take it out of
                        // the aggregate from this sample on.
                        let n = global - 1 - d.since;
                        scratch.iter_mut().for_each(|v| *v = 0.0);
                        relax.add_entry(&mut scratch, 1.0, d.eps, d.delta);
                        relax.propagate(n, &mut scratch, &mut tmp);
                        let dev = relax.deviation(&scratch);
                        let f = decay(n);
                        st.x = [d.x[0] * f, d.x[1] * f, d.x[2] * f];
                        st.g = config.rule.free_energy(&st.x, &dir);
                        st.chain = ChainState {
                            p_sub: rest.pi.p_sub + dev[0],
                            p_open: rest.pi.p_open + dev[1],
                        };
                        relax.advance(&mut scratch, &mut tmp);
                        events.push((s, changes.len()));
                        changes.extend(scratch.iter().map(|v| -wgt * v));
                        w_change[s] -= wgt;
                        dorm = None;
                    }
                    let still = g == st.gamma;
                    used += config.step(&mut st, g, &dir) as u64;
                    active += 1;
                    open_change = open_change.max((st.chain.p_open - rest.pi.p_open).abs());
                    if !(still && (st.g - g_rest).abs() <= tolerance) {
                        current[s] += wgt * st.chain.current_pa(io, is);
                        if variance {
                            var[s] += wgt * st.chain.current_variance_pa2(io, is);
                        }
                        continue;
                    }
                }
                // Join the aggregate at this sample (at the first sample: all at rest).
                if tolerance < 0.0 {
                    current[s] += wgt * st.chain.current_pa(io, is);
                    if variance {
                        var[s] += wgt * st.chain.current_variance_pa2(io, is);
                    }
                    continue;
                }
                let delta = [
                    st.chain.p_sub - rest.pi.p_sub,
                    st.chain.p_open - rest.pi.p_open,
                ];
                let eps = st.g - g_rest;
                let at = changes.len();
                events.push((s, at));
                changes.resize(at + dim, 0.0);
                relax.add_entry(&mut changes[at..], wgt, eps, delta);
                w_change[s] += wgt;
                dorm = Some(Dormant {
                    since: global,
                    delta,
                    eps,
                    x: st.x,
                });
            }
            self.states[k] = st;
            self.dormant[k] = dorm;
            self.open_change[k] = open_change;
        }
        // Advance the aggregate and add its current; a sample's changes in channel order
        // (the sort is stable, and each channel's events are in sample order).
        events.sort_by_key(|e| e.0);
        let (gi, gv) = (rest.current_gradient, rest.variance_gradient);
        let mut ev = 0;
        for s in 0..len {
            let agg = &mut self.agg[..dim];
            relax.advance(agg, &mut tmp);
            while ev < events.len() && events[ev].0 == s {
                let at = events[ev].1;
                for (a, c) in agg.iter_mut().zip(&changes[at..at + dim]) {
                    *a += c;
                }
                ev += 1;
            }
            self.agg_weight += w_change[s];
            let dev = relax.deviation(agg);
            current[s] += self.agg_weight * rest.current_pa + gi[0] * dev[0] + gi[1] * dev[1];
            if variance {
                var[s] += self.agg_weight * rest.variance_pa2
                    + gv[0] * dev[0]
                    + gv[1] * dev[1]
                    + rest.variance_quadratic(&relax.second_moment(agg));
            }
        }
        self.samples += len as u64;
        self.propagators += used;
        self.active_steps += active;
        RealizationBlock {
            current_pa: current,
            variance_pa2: var,
        }
    }
}
