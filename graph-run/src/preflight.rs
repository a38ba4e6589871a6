//! What a pipeline needs from this machine, checked before a run starts (and by `mpf check`):
//! the files its nodes read, and shared memory for its topics. The pipeline's own validation
//! is pure; these checks look at the disk and at `/dev/shm`.

use pipeline_spec::Pipeline;
use std::path::Path;

/// Config fields that name a file a node reads (the logger's `file` is what it writes).
const INPUT_FILE_FIELDS: &[&[&str]] = &[&["model"], &["file"], &["feed", "file"]];

/// Every problem found, each naming the node and field; empty when the run can start.
pub fn problems(pipeline: &Pipeline, recorders: &[&str]) -> Vec<String> {
    let mut found = Vec::new();
    let cwd = std::env::current_dir().map(|d| d.display().to_string()).unwrap_or_default();
    for node in pipeline.nodes.iter().filter(|n| !recorders.contains(&n.kind.as_str())) {
        for field in INPUT_FILE_FIELDS {
            let value = field.iter().try_fold(&node.config, |v, k| v.get(*k));
            let Some(path) = value.and_then(|v| v.as_str()) else { continue };
            if !Path::new(path).exists() {
                found.push(format!(
                    "node `{}`: config `{}` = \"{path}\" does not exist (relative paths are from {cwd}, where mpf runs)",
                    node.id,
                    field.join(".")
                ));
            }
        }
    }
    let need = shared_memory_bytes(pipeline);
    if let Some(free) = free_bytes("/dev/shm") {
        if need > free {
            found.push(format!(
                "the topics need about {} MiB of shared memory (bus.buffer_size = {} samples per subscriber) but \
                 /dev/shm has {} MiB free; nodes would die of SIGBUS. Lower bus.buffer_size or bus.spare_subscribers",
                need >> 20,
                pipeline.bus.buffer_size,
                free >> 20
            ));
        }
    }
    found
}

/// About what iceoryx2 maps for the topics: per topic, one sample per buffer slot of every
/// subscriber slot, plus its history.
pub fn shared_memory_bytes(pipeline: &Pipeline) -> u64 {
    pipeline
        .topics
        .iter()
        .map(|t| {
            let subscribers = (t.subscribers.len() + pipeline.bus.spare_subscribers) as u64;
            let slots = subscribers * pipeline.bus.buffer_size as u64 + pipeline.bus.history as u64 + 2;
            slots * t.ty.size() as u64
        })
        .sum()
}

fn free_bytes(path: &str) -> Option<u64> {
    let c_path = std::ffi::CString::new(path).ok()?;
    // SAFETY: a NUL-terminated path and a zeroed out-parameter the call fills.
    let mut stat: libc::statvfs = unsafe { std::mem::zeroed() };
    // SAFETY: as above; the return value is checked.
    if unsafe { libc::statvfs(c_path.as_ptr(), &mut stat) } != 0 {
        return None;
    }
    Some(stat.f_bavail as u64 * stat.f_frsize as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load(overrides: &[&str]) -> Pipeline {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let options = pipeline_spec::LoadOptions {
            overrides: overrides.iter().map(|o| pipeline_spec::parse_override(o).unwrap()).collect(),
            external_topics: vec![],
        };
        // The kinds `pipelines/replay.toml` runs.
        let kinds = [
            mpf_mocap_source::DESCRIPTOR,
            mpf_object_pose_stub::DESCRIPTOR,
            mpf_frame_transformer::DESCRIPTOR,
            mpf_mpfnet_infer::DESCRIPTOR,
            mpf_online_eval::DESCRIPTOR,
            mpf_logger::DESCRIPTOR,
        ];
        pipeline_spec::load_pipeline(&root.join("pipelines/replay.toml"), &kinds, &options).unwrap()
    }

    #[test]
    fn missing_input_files_and_too_much_shared_memory_are_named() {
        let pipeline =
            load(&["infer.config.model=/nonexistent/model.safetensors", "source.config.file=/nonexistent/in.mcap"]);
        let found = problems(&pipeline, &["logger"]);
        assert!(found.iter().any(|p| p.contains("node `infer`: config `model`")), "{found:?}");
        assert!(found.iter().any(|p| p.contains("node `source`: config `file`")), "{found:?}");
        assert!(!found.iter().any(|p| p.contains("node `logger`")), "a recorder's file is its output: {found:?}");
        let modest = shared_memory_bytes(&load(&[]));
        let huge = shared_memory_bytes(&load(&["bus.buffer_size=65536", "bus.spare_subscribers=64"]));
        assert!(modest < 64 << 20, "the shipped settings need {} MiB", modest >> 20);
        assert!(huge > 64 * modest, "{huge} vs {modest}");
    }
}
