//! Pipeline files come from users (and `--set` from their shell): loading one, whatever the
//! text, never panics; it gives a pipeline or diagnostics. The first line of an input is also
//! tried as a `--set` override. The file sits beside a copy of the shipped `common/` includes,
//! so the fuzzer reaches the merge and the validation, not only the parser.
#![no_main]

use bus_types::TopicType;
use libfuzzer_sys::fuzz_target;
use pipeline_spec::{load_pipeline, parse_override, LoadOptions, NodeKindDescriptor, NodeRole, PortDescriptor};
use std::path::PathBuf;
use std::sync::OnceLock;

const fn port(name: &'static str, ty: TopicType, required: bool) -> PortDescriptor {
    PortDescriptor { name, ty, required }
}

/// Stand-ins for the shipped kinds, with their ports (the real ones live in the node crates).
const KINDS: &[NodeKindDescriptor] = &[
    NodeKindDescriptor {
        kind: "mocap-source",
        binary: "x",
        role: NodeRole::Source,
        summary: "",
        inputs: &[],
        accepts_any_input: false,
        outputs: &[port("mocap", TopicType::MocapFrame, false), port("trials", TopicType::TrialAnnotation, false)],
        validate_config: pipeline_spec::validate_config_as::<serde_json::Value>,
    },
    NodeKindDescriptor {
        kind: "frame-transformer",
        binary: "x",
        role: NodeRole::Transform,
        summary: "",
        inputs: &[
            port("mocap", TopicType::MocapFrame, true),
            port("trials", TopicType::TrialAnnotation, false),
            port("object", TopicType::ObjectPoseEstimate, false),
        ],
        accepts_any_input: false,
        outputs: &[port("hand_in_object", TopicType::HandInObject, false)],
        validate_config: pipeline_spec::validate_config_as::<serde_json::Value>,
    },
    NodeKindDescriptor {
        kind: "logger",
        binary: "x",
        role: NodeRole::Sink,
        summary: "",
        inputs: &[],
        accepts_any_input: true,
        outputs: &[],
        validate_config: pipeline_spec::validate_config_as::<serde_json::Value>,
    },
];

fn scratch() -> &'static PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("mpf-fuzz-pipeline-{}", std::process::id()));
        let common = dir.join("common");
        std::fs::create_dir_all(&common).unwrap();
        let shipped = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../pipelines/common");
        for entry in std::fs::read_dir(shipped).unwrap().flatten() {
            std::fs::copy(entry.path(), common.join(entry.file_name())).unwrap();
        }
        dir
    })
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let path = scratch().join("fuzz.toml");
    std::fs::write(&path, text).unwrap();
    let overrides = text.lines().next().and_then(|line| parse_override(line).ok()).into_iter().collect();
    let options = LoadOptions { overrides, ..Default::default() };
    let _ = load_pipeline(&path, KINDS, &options);
});
