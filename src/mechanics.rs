//! Mechanics: the nonlinear finite-element model of the pressurized, bead-indented body
//! wall (MODEL.md section 1), and the deformation library the channels read.

pub mod library;

pub use library::{DeformationLibrary, LibraryError};
