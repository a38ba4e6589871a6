//! The peer's sink (mpf's logger): per sample, the source's send, the relay's receive and send
//! and its own receive time, written to OUT_FILE as text (one sample a line) when its input
//! closes.

use dora_node_api::{DoraNode, Event};
use mpf_dora_peer::now_ns;
use std::io::Write;

fn main() -> eyre::Result<()> {
    let (_node, mut events) = DoraNode::init_from_env()?;
    let out = std::env::var("OUT_FILE").unwrap_or_else(|_| "dora-latency.txt".into());
    let mut rows: Vec<[u64; 5]> = Vec::new();
    while let Some(event) = events.recv() {
        if let Event::Input { data, .. } = event {
            let received = now_ns();
            let bytes: &[u8] = (&data).try_into()?;
            let word = |i: usize| u64::from_le_bytes(bytes[i * 8..i * 8 + 8].try_into().expect("8 bytes"));
            rows.push([word(1), word(0), word(2), word(3), received]);
        }
    }
    let mut file = std::io::BufWriter::new(std::fs::File::create(&out)?);
    writeln!(file, "seq source_send relay_recv relay_send sink_recv")?;
    for [seq, a, b, c, d] in rows {
        writeln!(file, "{seq} {a} {b} {c} {d}")?;
    }
    Ok(())
}
