//! What `mpf train` and `mpf eval` compute, as a library: the CLI parses arguments and calls
//! it, and so can any other front end (a notebook binding, a bench).
//!
//! - [`dataset`]: a recording (or several) as a motion prior field and reach tracks.
//! - [`experiment`]: one object's experiment per protocol fold (train, score, kNN), and a
//!   trained model scored along every reach.
//! - [`protocols`]: the folds of each protocol, and one configuration trained and scored on
//!   every object of every fold (a row of `mpf eval`'s results).
//! - [`results`]: `results.md`, `results.csv` and the plots, from pure writers.
//! - [`reach_report`]: the "along the reach" tables and charts of `mpf eval`.
//! - [`training`]: a model file's objects trained (MPFNet and the sequence head, one noise).
//! - [`shift`]: the domain-shift protocol: trained on one kinematic family, scored on others.
//! - [`plot`]: the SVG line charts the reports (and `mpf annotate`, `mpf inspect`) draw.

pub mod dataset;
pub mod experiment;
pub mod plot;
pub mod protocols;
pub mod reach_report;
pub mod results;
pub mod shift;
pub mod training;
