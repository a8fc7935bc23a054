//! NWB 2.x (Neurodata Without Borders) files: the field's format for sharing
//! intracellular recordings (DANDI archives it), written and read through the system
//! libhdf5 (`hdf5-metno`).
//!
//! * [`h5`] — the HDF5 layer: typed attribute, dataset, reference and link helpers with
//!   errors naming file and object, bounded reads. Nothing NWB-specific; a reader of other
//!   labs' NWB files builds on it.
//! * [`table`] — hdmf-common DynamicTables (columns, ragged indices, table regions,
//!   TimeSeries references) as pynwb writes them.
//! * [`NwbWriter`] — an NWBFile streamed one TimeSeries at a time to a temporary file,
//!   renamed over the output when finished: devices, intracellular electrodes,
//!   VoltageClampSeries and other TimeSeries, the icephys tables (intracellular,
//!   simultaneous, sequential recordings), processing modules with analysis tables.
//! * [`read_nwb`] — an NWB icephys file back into a [`Recording`](crate::sources::Recording)
//!   by its tables (what `open_recording` calls for an HDF5 file).
//!
//! `docs/nwb.md` says what is written where and how the files are validated.

pub mod h5;
pub mod layout;
mod reader;
pub mod stored;
pub mod table;
mod writer;

pub use reader::{MAX_ELEMENTS, ReadError, read_nwb};
pub use writer::{
    AttrValue, DeviceInfo, ElectrodeInfo, FileInfo, NwbWriter, PatchClamp, Place, RecordingRow,
    SeriesData, SeriesKind, SubjectInfo, WriteError, WriteReport, temp_path,
};
