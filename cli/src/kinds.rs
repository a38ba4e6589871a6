//! Every node kind this build knows: the registry the validator and launcher consult.

use pipeline_spec::NodeKindDescriptor;

/// The node kinds, as their crates describe them.
pub fn node_kinds() -> Vec<NodeKindDescriptor> {
    vec![
        mpf_mocap_source::DESCRIPTOR,
        mpf_frame_transformer::DESCRIPTOR,
        mpf_mpfnet_infer::DESCRIPTOR,
        mpf_object_pose_stub::DESCRIPTOR,
        mpf_noise_augmenter::DESCRIPTOR,
        mpf_wrist_controller::DESCRIPTOR,
        mpf_online_eval::DESCRIPTOR,
        mpf_natnet_sim::DESCRIPTOR,
        mpf_logger::DESCRIPTOR,
        mpf_foxglove_view::DESCRIPTOR,
        mpf_lsl::OUTLET_DESCRIPTOR,
        mpf_lsl::INLET_DESCRIPTOR,
        pipeline_spec::hosts::LINK_DESCRIPTOR,
    ]
}

/// The kinds whose config `file` is what they write, not a file they read: loggers (they take
/// any input) and the LSL recorder.
pub fn file_writers() -> Vec<&'static str> {
    node_kinds()
        .iter()
        .filter(|k| k.accepts_any_input || k.kind == mpf_lsl::INLET_DESCRIPTOR.kind)
        .map(|k| k.kind)
        .collect()
}
