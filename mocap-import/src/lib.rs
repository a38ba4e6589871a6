//! Takes as labs export them, read as the mocap frames a live capture gives.
//!
//! Every format is read by a [`TakeReader`]: a header, then one [`RawFrame`] at a time (bodies
//! and markers, metres, Z-up), so memory stays flat with a take's length. [`Import`] turns those
//! frames into [`bus_types::MocapFrame`]s: the file's own bodies, and bodies solved from markers by a
//! [`MarkerSet`]. [`detect`] finds the format from the content; [`inspect`] summarises a take
//! before anything is imported.
//!
//! Pure file reading: no bus, no MCAP (the CLI writes the recording).

pub mod c3d;
mod detect;
mod error;
pub mod export;
mod import;
pub mod inspect;
pub mod marker_set;
pub mod motive_csv;
pub mod qtm_tsv;
mod take;

pub use detect::{detect, open_take};
pub use error::{ImportError, Location};
pub use import::{BodyChoice, Import, ImportSummary};
pub use inspect::{inspect, InspectOptions, Inspector, TakeReport};
pub use marker_set::{kabsch, BodySolver, MarkerSet};
pub use take::{metres_per_unit, BodySample, RawFrame, TakeFormat, TakeHeader, TakeReader, UpAxis};
