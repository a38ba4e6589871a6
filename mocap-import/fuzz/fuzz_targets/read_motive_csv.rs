//! `mpf import` of a motive csv take from outside: see `common.rs` for what is checked.
#![no_main]

#[path = "common.rs"]
mod common;

use libfuzzer_sys::fuzz_target;
use mocap_import::export::Export;
use std::sync::OnceLock;

fn seeds() -> &'static [Vec<u8>; 2] {
    static SEEDS: OnceLock<[Vec<u8>; 2]> = OnceLock::new();
    SEEDS.get_or_init(|| [common::written(Export::MotiveBodies), common::written(Export::MotiveMarkers)])
}

fuzz_target!(|data: &[u8]| {
    let seed = &seeds()[usize::from(data.first().is_some_and(|b| b & 4 == 4))];
    let bytes = common::take_bytes(data, seed);
    if let Ok(mut take) = mocap_import::motive_csv::MotiveCsv::new("fuzz.csv", bytes.as_slice(), None) {
        common::check(&mut take);
    }
});
