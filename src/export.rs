//! Exports of recordings and their analyses to formats other tools read.
//!
//! * [`nwb`] — one cell or one worm (Patchmaster bundles, MCAP sessions) to an NWB 2.x file
//!   with the icephys structure, metadata and, when asked, QC, measurements and predicted
//!   currents (`wormtouch export --nwb`, `docs/nwb.md`).

pub mod nwb;
