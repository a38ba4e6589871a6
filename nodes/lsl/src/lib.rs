//! Lab Streaming Layer in and out of an mpf graph, with the official liblsl (the `lsl` crate).
//!
//! - [`outlet`] (`lsl-outlet`): every prediction as a sample of an LSL stream (`<name>-predictions`,
//!   one channel per field, labels and units in the stream's description) and every commit as a
//!   marker (`<name>-commits`, the committed pre-shape's name). A sample's LSL timestamp is its
//!   capture time, on LSL's clock.
//! - [`inlet`] (`lsl-inlet`): other LSL streams (EMG, EEG, eye trackers, task markers: any channel
//!   count and format, regular or irregular) recorded into an MCAP beside the run's, each sample
//!   with its LSL time and the same instant on mpf's clock.
//! - [`clock`]: the one mapping between LSL's clock and mpf's, measured and stored.

//!
//! Without the `liblsl` feature (default on) the crate is [`kinds`] alone: what `mpf`'s registry
//! of node kinds needs, without building liblsl from source.

#[cfg(feature = "liblsl")]
pub mod clock;
#[cfg(feature = "liblsl")]
pub mod inlet;
pub mod kinds;
#[cfg(feature = "liblsl")]
pub mod outlet;

#[cfg(feature = "liblsl")]
pub use inlet::InletRecorder;
pub use kinds::{InletConfig, OutletConfig, INLET_DESCRIPTOR, OUTLET_DESCRIPTOR, PREDICTION};
#[cfg(feature = "liblsl")]
pub use outlet::PredictionOutlet;

/// The source id prefix of mpf's own outlets: an inlet leaves them out unless asked.
pub const OWN_SOURCE_PREFIX: &str = "mpf:";
