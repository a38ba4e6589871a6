//! The latency floor of the demo graph: the same computation in one process and one thread,
//! with no IPC. The synthetic session the demo's source streams (seed 7, 240 Hz), paced on the
//! same schedule (each frame stamped with its capture time when it is due), the object-pose
//! stub and the frame transformer configured as `common/prediction-graph.toml` configures them,
//! and the node's own `GraspPredictor` on the shipped model. What the graph adds over this is
//! what its processes, queues and wake-ups cost.

use bus_types::SampleFlags;
use mpf_mocap_source::SourceItem;
use std::time::{Duration, Instant};

/// Capture-to-prediction latencies (ns, sorted) of `seconds` of the demo's session, computed in
/// this thread on the demo's schedule.
pub fn capture_to_prediction(seconds: f64, model: &std::path::Path) -> anyhow::Result<Vec<u64>> {
    let source = mpf_mocap_source::SyntheticConfig { seed: 7, ..Default::default() };
    let session = synthetic_rig::Session::new(&object_catalogue::Catalogue::ycb(), source.session_options())?;
    let stub_config =
        mpf_object_pose_stub::Config { mode: mpf_object_pose_stub::StubMode::Estimated, seed: 7, ..Default::default() };
    let mut stub = mpf_object_pose_stub::PoseEstimatorStub::new(stub_config);
    let transformer_config = mpf_frame_transformer::Config { max_object_age_ms: 100.0, ..Default::default() };
    let mut transformer = mpf_frame_transformer::FrameTransformer::new(transformer_config);
    transformer.use_estimates();
    let file = mpfnet::checkpoint::ModelFile::load(model)?;
    let mut predictor = mpf_mpfnet_infer::GraspPredictor::new(file, grasp_model::ReachConfig::default())?;

    // The source's own schedule, paced at 1x: it stamps each item with its wall-clock capture
    // time when it is due, as the mocap-source node does.
    let mut schedule = mpf_mocap_source::Schedule::new(mpf_mocap_source::Pacing::from_speed(1.0));
    let started = Instant::now();
    let (mut latencies, mut out, mut valid) = (Vec::new(), Vec::new(), 0usize);
    let mut trials = session.into_iter();
    while started.elapsed().as_secs_f64() < seconds {
        if schedule.queued() < 2 {
            let Some(trial) = trials.next() else { break };
            schedule.push(mpf_mocap_source::trial_items(&trial));
        }
        if let Some(wait) = schedule.next_due_in(node_kit::now_ns()) {
            wait_until(node_kit::now_ns() + wait.as_nanos() as u64);
        }
        for item in schedule.due(node_kit::now_ns()) {
            match item {
                SourceItem::Trial(a) => {
                    stub.on_trial(&a);
                    transformer.on_trial(&a);
                }
                SourceItem::Frame(frame) => {
                    for estimate in stub.on_frame(&frame) {
                        transformer.accept_estimate(&estimate, &mut out);
                    }
                    transformer.accept_frame(&frame, node_kit::now_ns(), &mut out);
                    for (hand, _) in out.drain(..) {
                        let p = predictor.predict(&hand);
                        latencies.push(node_kit::now_ns().saturating_sub(hand.trace.capture_ns));
                        valid += usize::from(p.flags.contains(SampleFlags::VALID));
                    }
                }
            }
        }
    }
    anyhow::ensure!(valid > 0, "the floor run made no valid prediction");
    latencies.sort_unstable();
    Ok(latencies)
}

/// Sleeps until `due_ns` on the realtime clock: a sleep to within 200 us, then a spin, so the
/// floor is not the kernel's timer slack.
fn wait_until(due_ns: u64) {
    loop {
        let now = node_kit::now_ns();
        if now >= due_ns {
            return;
        }
        let left = due_ns - now;
        if left > 200_000 {
            std::thread::sleep(Duration::from_nanos(left - 200_000));
        } else {
            std::hint::spin_loop();
        }
    }
}
