//! The README's commands stay true: CI runs its test command verbatim, its main command
//! names a shipped pipeline that validates, and its tour uses real subcommands.

use clap::CommandFactory;
use std::path::Path;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap()
}

fn readme_command(after_comment: &str) -> String {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let mut lines = readme.lines().skip_while(|l| !l.starts_with(after_comment)).skip(1);
    lines
        .find(|l| !l.trim_start().starts_with('#'))
        .unwrap_or_else(|| panic!("README has no command after `{after_comment}`"))
        .trim()
        .to_string()
}

#[test]
fn ci_runs_the_readme_test_command() {
    let test_command = readme_command("# 2. Run the suite");
    let ci = std::fs::read_to_string(root().join(".ci/run")).unwrap();
    assert!(ci.lines().any(|l| l.trim() == test_command), ".ci/run must run `{test_command}`");
}

#[test]
fn the_main_command_runs_a_shipped_pipeline() {
    let main_command = readme_command("# 1. Build every binary");
    let pipeline = main_command.split_whitespace().find(|w| w.ends_with(".toml")).expect("a pipeline file");
    let loaded = pipeline_spec::load_pipeline(&root().join(pipeline), &mpf::node_kinds(), &Default::default()).unwrap();
    // Every file a node of the main pipeline reads (a recording, a model) is committed.
    let mut files = 0;
    for node in &loaded.nodes {
        for key in ["file", "model"] {
            if let Some(path) = node.config.get(key).and_then(|v| v.as_str()) {
                if node.kind == "logger" {
                    continue;
                }
                assert!(root().join(path).is_file(), "node `{}` reads {path}, which must be committed", node.id);
                files += 1;
            }
        }
    }
    assert!(files >= 1, "the main pipeline reads a shipped file");
}

#[test]
fn the_tour_uses_real_subcommands() {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let command = mpf::Cli::command();
    let known: Vec<&str> = command.get_subcommands().map(|c| c.get_name()).collect();
    let mut in_code = false;
    let mut checked = 0;
    for line in readme.lines() {
        if line.starts_with("```") {
            in_code = !in_code;
            continue;
        }
        let Some(rest) = line.strip_prefix("mpf ").or_else(|| line.strip_prefix("target/release/mpf ")) else {
            continue;
        };
        if !in_code {
            continue;
        }
        checked += 1;
        let line = format!("mpf {rest}");
        let sub = line.split_whitespace().nth(1).unwrap();
        assert!(known.contains(&sub), "README uses unknown subcommand `{sub}`");
    }
    assert!(checked >= 8, "the tour lists the commands");
}
