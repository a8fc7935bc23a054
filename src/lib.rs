//! wormtouch: a lab-instrument companion and stimulus planner for patch-clamp rigs that
//! record from C. elegans touch receptor neurons.
//!
//! The crate follows the data flow of `docs/ARCHITECTURE.md`:
//!
//! ```text
//! sources ─► samples ─► stimulus ─► mechanics ─► channels ─► predict ─► views
//! (mcap, heka, serial, protocol)  (deformation library)  (ensemble)  (tui, figures)
//!                └─► analysis (qc, peaks) ──────────────────────────────►
//! ```
//!
//! No stage imports a later one: `mechanics` and `channels` know nothing of tokio, ratatui
//! or clap.

#![warn(missing_docs)]

pub mod analysis;
pub mod atomic;
pub mod channels;
pub mod demo;
pub mod export;
pub mod figures;
pub mod fit;
pub mod mechanics;
pub mod predict;
pub mod protocol;
pub mod rig;
pub mod scene;
pub mod sources;
pub mod stimulus;
pub mod sweep;
pub mod tui;
