//! The voltages the simulated board plays: a protocol's sweeps at the rig's gain.
//!
//! The command channel is the protocol's ideal command (what the DAC puts out), the
//! photodiode channel the stack's motion, i.e. the command through the rig's command
//! filter (`rig::CommandFilter`); both at `volts_per_um`.

use std::path::Path;

use anyhow::{Context, bail};
use wormtouch::protocol::{Clamp, Protocol};
use wormtouch::rig::RigSettings;

/// One sweep's channels, V.
pub struct SweepWave {
    /// Start within the family, s.
    pub t0_s: f64,
    /// Piezo command, V.
    pub command_v: Vec<f64>,
    /// Photodiode, V.
    pub photodiode_v: Vec<f64>,
}

/// What to play.
pub struct Plan {
    /// Sample rate, Hz.
    pub sample_rate_hz: f64,
    /// The sweeps, in order.
    pub sweeps: Vec<SweepWave>,
}

/// Reads the protocol at `path` and turns it into voltages.
pub fn load(path: &Path, rig: &RigSettings) -> anyhow::Result<Plan> {
    let protocol = Protocol::from_file_with_rig(path, rig)?;
    if protocol.clamp != Clamp::Displacement {
        bail!(
            "{}: device-sim plays displacement-clamp protocols; this one is {}",
            path.display(),
            protocol.clamp.name()
        );
    }
    let mut sweeps = Vec::with_capacity(protocol.sweep_count());
    for sweep in protocol.sweeps() {
        let motion = sweep.motion(rig).with_context(|| {
            format!("{}: sweep {}: rig filter", path.display(), sweep.index + 1)
        })?;
        sweeps.push(SweepWave {
            t0_s: sweep.t0_ms * 1e-3,
            command_v: sweep.command.iter().map(|&d| rig.um_to_volts(d)).collect(),
            photodiode_v: motion.iter().map(|&d| rig.um_to_volts(d)).collect(),
        });
    }
    Ok(Plan {
        sample_rate_hz: protocol.sample_rate_hz,
        sweeps,
    })
}
