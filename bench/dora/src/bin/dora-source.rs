//! The peer's source: SAMPLES samples of 1 KB at RATE_HZ, each carrying its send time
//! (CLOCK_REALTIME ns, bytes 0..8), paced by sleeping to each deadline as mpf's replay is.

use dora_node_api::dora_core::config::DataId;
use dora_node_api::{DoraNode, MetadataParameters};
use mpf_dora_peer::{env_number, now_ns, SAMPLE_BYTES};
use std::time::{Duration, Instant};

fn main() -> eyre::Result<()> {
    let (mut node, _events) = DoraNode::init_from_env()?;
    let rate = env_number("RATE_HZ", 1000.0);
    let samples = env_number("SAMPLES", 60_000.0) as u64;
    let output = DataId::from("out".to_owned());
    let period = Duration::from_secs_f64(1.0 / rate);
    let start = Instant::now() + Duration::from_millis(500); // the readers are up
    let mut payload = vec![0u8; SAMPLE_BYTES];
    for i in 0..samples {
        let deadline = start + period * i as u32;
        if let Some(wait) = deadline.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        payload[8..16].copy_from_slice(&i.to_le_bytes());
        payload[0..8].copy_from_slice(&now_ns().to_le_bytes());
        node.send_output_bytes(output.clone(), MetadataParameters::default(), payload.len(), &payload)?;
    }
    Ok(())
}
