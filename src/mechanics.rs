//! Mechanics: the nonlinear finite-element model of the pressurized, bead-indented body
//! wall (MODEL.md section 1), and the deformation library the channels read.
//!
//! Pipeline: [`find_no_stress`] pressurizes a free tube slice to find the stress-free
//! geometry (R0, t0, L0); [`IndentationModel`] meshes the upper half of the body wall in
//! that geometry (quarter model, graded toward the bead), restores the pressurized state,
//! glues the lower half, and indents with a rigid frictionless sphere under displacement
//! control; [`build_library`] tabulates the deformation gradient on the inner surface and
//! the force over a grid of depths; [`load_or_build`] caches it on disk.

pub mod cache;
pub mod ccx;
pub(crate) mod contact;
mod duo;
pub mod element;
pub(crate) mod energy;
pub(crate) mod indent;
pub(crate) mod library;
pub(crate) mod mesh;
pub(crate) mod ordering;
pub(crate) mod pressurize;
pub mod reference;
pub mod solver;
pub mod study;
mod tree_llt;

pub use indent::{IndentationModel, MeshInfo, MeshParams};
pub use library::{DeformationLibrary, LibraryError};
pub use pressurize::{
    ElementChoice, NoStressGeometry, RingState, RingWorkspace, TubeLoads, find_no_stress,
    pressurize_ring, pressurize_ring_from,
};
pub use solver::{
    Control, Factorization, LuVariant, NewtonParams, Progress, SolveError, SolveReport, StepReport,
    TimeSplit,
};
pub use study::{LibraryParams, MechanicsResult, Profile, cache_key, solve_scene};

use std::path::Path;

use crate::scene::MechanicsScene;

/// Builds the deformation library of a scene over depths 0..=`w_max_um` (the entry point
/// the channels call), with the convergence record of the solve.
pub fn build_library(
    scene: &MechanicsScene,
    w_max_um: f64,
    params: &LibraryParams,
    observer: &mut dyn FnMut(Progress) -> Control,
) -> Result<(DeformationLibrary, SolveReport), SolveError> {
    let r = solve_scene(scene, w_max_um, params, observer)?;
    Ok((r.library, r.report))
}

/// Loads the scene's library from `cache_dir` if present (and valid), else builds it with
/// default [`LibraryParams`] and stores it. The report is `None` for a cache hit.
///
/// Processes that share the cache build each library once: the first takes the lock file
/// `<key>.wtlib.lock`, the others wait for its library ([`crate::atomic::build_once`]);
/// the file is written atomically.
pub fn load_or_build(
    scene: &MechanicsScene,
    w_max_um: f64,
    cache_dir: &Path,
    observer: &mut dyn FnMut(Progress) -> Control,
) -> Result<(DeformationLibrary, Option<SolveReport>), SolveError> {
    use crate::atomic::{BuildOnceError, Origin, build_once};
    let params = LibraryParams::default();
    let key = cache_key(scene, w_max_um, &params)?;
    let file = cache::cache_file(cache_dir, &key);
    let mut report = None;
    let load = || cache::read(&file).ok().filter(|lib| lib.scene_key == key);
    let build = || {
        build_library(scene, w_max_um, &params, observer).map(|(lib, r)| {
            report = Some(r);
            lib
        })
    };
    let store = |lib: &DeformationLibrary| {
        cache::write(&file, lib).map_err(|e| SolveError::Cache(e.to_string()))
    };
    match build_once(&file, load, build, store) {
        Ok((lib, Origin::Loaded)) => Ok((lib, None)),
        Ok((lib, Origin::Built)) => Ok((lib, report)),
        Err(BuildOnceError::Build(e)) => Err(e),
        Err(e) => Err(SolveError::Cache(e.to_string())),
    }
}
