//! The peer's middle node (mpf's transformer): takes each sample, stamps its receive and send
//! times (bytes 16..24, 24..32) and passes it on.

use dora_node_api::dora_core::config::DataId;
use dora_node_api::{DoraNode, Event, MetadataParameters};
use mpf_dora_peer::now_ns;

fn main() -> eyre::Result<()> {
    let (mut node, mut events) = DoraNode::init_from_env()?;
    let output = DataId::from("out".to_owned());
    let mut payload = Vec::new();
    while let Some(event) = events.recv() {
        if let Event::Input { data, .. } = event {
            let received = now_ns();
            let bytes: &[u8] = (&data).try_into()?;
            payload.clear();
            payload.extend_from_slice(bytes);
            payload[16..24].copy_from_slice(&received.to_le_bytes());
            payload[24..32].copy_from_slice(&now_ns().to_le_bytes());
            node.send_output_bytes(output.clone(), MetadataParameters::default(), payload.len(), &payload)?;
        }
    }
    Ok(())
}
