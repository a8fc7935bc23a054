//! Mechanics: the nonlinear finite-element model of the pressurized, bead-indented body
//! wall (MODEL.md section 1), and the deformation library the channels read.
//!
//! Pipeline: [`find_no_stress`] pressurizes a free tube slice to find the stress-free
//! geometry (R0, t0, L0); [`IndentationModel`] meshes the upper half of the body wall in
//! that geometry (quarter model, graded toward the bead), restores the pressurized state,
//! glues the lower half, and indents with a rigid frictionless sphere under displacement
//! control; [`build_library`] tabulates the deformation gradient on the inner surface and
//! the force over a grid of depths; [`load_or_build`] caches it on disk.

pub mod contact;
pub mod element;
pub mod indent;
pub mod library;
pub mod mesh;
pub mod pressurize;
pub mod reference;
pub mod solver;

pub use indent::{IndentationModel, MeshInfo, MeshParams};
pub use library::{DeformationLibrary, LibraryError};
pub use pressurize::{
    ElementChoice, NoStressGeometry, RingState, TubeLoads, find_no_stress, pressurize_ring,
};
pub use solver::{Control, NewtonParams, Progress, SolveError, SolveReport, StepReport, TimeSplit};
