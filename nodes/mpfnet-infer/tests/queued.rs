//! Queued samples through the networks together give the bits of one by one.

mod stream;

use grasp_model::ReachConfig;
use mpf_mpfnet_infer::GraspPredictor;

#[test]
fn a_queue_gives_the_same_bytes_as_one_sample_at_a_time() {
    let model = stream::shipped_model();
    let hands = stream::reaches(&model, 8);
    let mut alone = GraspPredictor::new(model.clone(), ReachConfig::default()).unwrap();
    let one_by_one: Vec<_> = hands.iter().map(|h| alone.predict(h)).collect();
    let mut queued = GraspPredictor::new(model, ReachConfig::default()).unwrap();
    let mut together = Vec::new();
    // Queues of every length from 1 to 45 (past MAX_QUEUED), then again.
    let (mut at, mut len) = (0, 1);
    while at < hands.len() {
        let end = (at + len).min(hands.len());
        queued.predict_queued(&hands[at..end], &mut together);
        at = end;
        len = len % 45 + 1;
    }
    assert_eq!(together.len(), hands.len());
    for (s, (a, b)) in one_by_one.iter().zip(&together).enumerate() {
        assert_eq!(bytemuck::bytes_of(a), bytemuck::bytes_of(b), "sample {s}: {a:?}\n against {b:?}");
    }
    assert_eq!(alone.stats, queued.stats);
    // The stream exercised every path: bad input, the sequence head, commits.
    let stats = alone.stats;
    assert!(stats.invalid_input >= 3 && stats.in_reach > hands.len() as u64 / 3, "{stats:?}");
    let committed = one_by_one.iter().filter(|p| p.reach.flags.contains(bus_types::ReachFlags::COMMITTED)).count();
    assert!(committed > 100, "{committed} committed predictions");
}
