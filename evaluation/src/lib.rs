//! What `mpf train` and `mpf eval` compute, as a library: the CLI parses arguments and calls
//! it, and so can any other front end (a notebook binding, a bench).
//!
//! - [`dataset`]: a recording (or several) as a motion prior field and reach tracks.
//! - [`experiment`]: one object's experiment per protocol fold (train, score, kNN), and a
//!   trained model scored along every reach.
//! - [`reach_report`]: the "along the reach" tables and charts of `mpf eval`.
//! - [`plot`]: the SVG line charts the reports (and `mpf annotate`, `mpf inspect`) draw.

pub mod dataset;
pub mod experiment;
pub mod plot;
pub mod reach_report;
