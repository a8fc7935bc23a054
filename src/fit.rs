//! Fitting the model to measurements.
//!
//! [`pressure`] fits the internal pressure p of a worm (optionally E too) to a
//! force–indentation series, with a 95 % profile-likelihood interval, through a cached
//! grid of force–indentation curves over p ([`grid`]) interpolated in log p. [`data`]
//! reads the series from CSV; [`numeric`] holds the one-dimensional tools the fit needs
//! (natural cubic splines, Brent's minimizer, the Student-t quantile). See `docs/fit.md`.

pub mod data;
pub mod grid;
pub mod numeric;
pub mod pressure;

pub use data::{DataError, ForceData};
pub use grid::{ForceGrid, GridError, GridSpec};
pub use pressure::{FitError, FitOptions, FreeParams, PressureFit};
