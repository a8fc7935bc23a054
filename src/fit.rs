//! Fitting the model to measurements.
//!
//! [`pressure`] fits the internal pressure p of a worm (optionally E too) to a
//! force–indentation series, with a 95 % profile-likelihood interval, through a cached
//! grid of force–indentation curves over p ([`grid`]) interpolated in log p. [`data`]
//! reads the series from CSV; [`force_recording`] reads it from a recording's force
//! trace, one point per held step at its plateau ([`plateau`]); [`numeric`] holds the
//! one-dimensional tools the fit needs (natural cubic splines, Brent's minimizer, the
//! Student-t quantile).
//!
//! [`channels`] fits the gating parameters of the channel model to a recorded current,
//! once per realization of the population, then averages (Appendix 12). See `docs/fit.md`.

pub mod channels;
pub mod data;
pub mod force_recording;
pub mod grid;
pub mod numeric;
pub mod plateau;
pub mod pressure;

pub use data::{DataError, ForceData};
pub use force_recording::{ForceRecordingError, RecordedForce};
pub use grid::{ForceGrid, GridError, GridSpec};
pub use plateau::PlateauParams;
pub use pressure::{FitError, FitOptions, FreeParams, PressureFit};
