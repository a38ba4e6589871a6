//! Validation cases are data: every `pipelines/invalid/*.toml` names, in its first line, the
//! line:column and message it must produce; every shipped pipeline must validate.

use pipeline_spec::{load_pipeline, parse_override, LoadOptions};
use std::path::{Path, PathBuf};

fn pipelines_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().join("pipelines")
}

fn toml_files(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    files
}

#[test]
fn every_invalid_pipeline_reports_its_line_column_and_message() {
    let files = toml_files(&pipelines_dir().join("invalid"));
    assert!(files.len() >= 12, "the invalid cases are there");
    for file in files {
        let text = std::fs::read_to_string(&file).unwrap();
        let expect = text
            .lines()
            .next()
            .and_then(|l| l.strip_prefix("# expect: "))
            .unwrap_or_else(|| panic!("{} lacks an `# expect:` line", file.display()));
        let (position, message) = expect.split_once(' ').unwrap();
        let (line, column) = position.split_once(':').unwrap();
        let (line, column): (usize, usize) = (line.parse().unwrap(), column.parse().unwrap());
        let diagnostics = load_pipeline(&file, &mpf::node_kinds(), &LoadOptions::default())
            .expect_err(&format!("{} must be rejected", file.display()));
        let found = diagnostics.0.iter().any(|d| {
            let location = d.location.as_ref();
            let rendered = d.to_string();
            location.is_some_and(|l| l.line == line && l.column == column && l.file == file)
                && rendered.contains(message)
        });
        assert!(found, "{}: expected `{line}:{column} {message}`, got:\n{diagnostics}", file.display());
        // `# only:` on the second line: that diagnostic and no follow-on errors.
        if text.lines().nth(1).is_some_and(|l| l.starts_with("# only:")) {
            assert_eq!(diagnostics.0.len(), 1, "{}: one problem expected, got:\n{diagnostics}", file.display());
        }
    }
}

#[test]
fn every_shipped_pipeline_validates() {
    let kinds = mpf::node_kinds();
    // Fragments for `mpf attach` are checked against the demo graph's topics.
    let replay = load_pipeline(&pipelines_dir().join("demo.toml"), &kinds, &LoadOptions::default()).unwrap();
    for file in toml_files(&pipelines_dir()) {
        // Fragments for `mpf attach` read the topics of a running pipeline.
        let external = replay.topics.iter().map(|t| (t.name.clone(), t.ty)).collect();
        let options = LoadOptions { overrides: vec![], external_topics: external };
        if let Err(d) = load_pipeline(&file, &kinds, &options) {
            panic!("{} does not validate:\n{d}", file.display());
        }
    }
}

#[test]
fn includes_merge_and_overrides_apply() {
    let kinds = mpf::node_kinds();
    let file = pipelines_dir().join("flow-replay.toml");
    let plain = load_pipeline(&file, &kinds, &LoadOptions::default()).unwrap();
    assert_eq!(plain.name, "flow-replay");
    assert_eq!(
        plain.nodes.iter().map(|n| n.id.as_str()).collect::<Vec<_>>(),
        ["source", "transformer", "logger"],
        "graph order"
    );
    assert_eq!(plain.files.len(), 2, "the include was read");
    assert_eq!(plain.bus.buffer_size, 1024);
    let logger = plain.node("logger").unwrap();
    assert_eq!(
        logger.inputs[0].topics,
        ["source.mocap", "source.trials", "transformer.hand_in_object"],
        "wildcard resolved"
    );

    let overrides = vec![
        parse_override("source.config.speed=3.5").unwrap(),
        parse_override("source.config.file=other.mcap").unwrap(),
    ];
    let over = load_pipeline(&file, &kinds, &LoadOptions { overrides, external_topics: vec![] }).unwrap();
    assert_eq!(over.node("source").unwrap().config["speed"], 3.5);
    assert_eq!(over.node("source").unwrap().config["file"], "other.mcap");

    let bad = vec![parse_override("source.config.speeed=3").unwrap()];
    let err = load_pipeline(&file, &kinds, &LoadOptions { overrides: bad, external_topics: vec![] }).unwrap_err();
    let d = &err.0[0];
    assert_eq!(d.location.as_ref().unwrap().file, Path::new("<--set>"));
    assert!(d.to_string().contains("unknown field `speeed`"), "{err}");
    assert!(parse_override("nodots=1").is_err());

    // A typo in the node id names the nodes there are (it used to say "missing field `kind`").
    let typo = vec![parse_override("sorce.config.speed=2").unwrap()];
    let err = load_pipeline(&file, &kinds, &LoadOptions { overrides: typo, external_topics: vec![] }).unwrap_err();
    assert_eq!(err.0.len(), 1, "one error, no follow-ons: {err}");
    let message = err.0[0].to_string();
    assert!(message.contains("no node `sorce`") && message.contains("did you mean `source`?"), "{message}");
    // An explicit `nodes.` prefix addresses the same node.
    let prefixed = vec![parse_override("nodes.source.config.speed=2.5").unwrap()];
    let over = load_pipeline(&file, &kinds, &LoadOptions { overrides: prefixed, external_topics: vec![] }).unwrap();
    assert_eq!(over.node("source").unwrap().config["speed"], 2.5);
}

#[test]
fn include_cycles_and_missing_includes_are_errors() {
    let dir = std::env::temp_dir().join(format!("mpf-incl-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("a.toml"), "include = [\"b.toml\"]\n").unwrap();
    std::fs::write(dir.join("b.toml"), "include = [\"a.toml\"]\n").unwrap();
    std::fs::write(dir.join("c.toml"), "include = [\"nope.toml\"]\n").unwrap();
    let kinds = mpf::node_kinds();
    let cycle = load_pipeline(&dir.join("a.toml"), &kinds, &LoadOptions::default()).unwrap_err();
    assert!(cycle.to_string().contains("include cycle"), "{cycle}");
    let missing = load_pipeline(&dir.join("c.toml"), &kinds, &LoadOptions::default()).unwrap_err();
    assert!(missing.to_string().contains("c.toml:1:12") && missing.to_string().contains("does not exist"), "{missing}");
    std::fs::remove_dir_all(&dir).unwrap();
}
