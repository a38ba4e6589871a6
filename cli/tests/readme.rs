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
    let main_command = readme_command("# 1. Build the demo's binaries");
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

/// The packages the `build-demo` alias of .cargo/config.toml builds.
fn build_demo_packages() -> Vec<String> {
    let config = std::fs::read_to_string(root().join(".cargo/config.toml")).unwrap();
    let config: toml::Table = toml::from_str(&config).unwrap();
    let alias = config["alias"]["build-demo"].as_array().expect("the build-demo alias is a list");
    let words: Vec<&str> = alias.iter().map(|w| w.as_str().unwrap()).collect();
    words.windows(2).filter(|w| w[0] == "-p").map(|w| w[1].to_string()).collect()
}

#[test]
fn the_main_command_builds_every_binary_its_pipeline_runs_and_nothing_heavy_besides() {
    let main_command = readme_command("# 1. Build the demo's binaries");
    assert!(main_command.starts_with("cargo build-demo && target/release/mpf run "), "{main_command}");
    let pipeline = main_command.split_whitespace().find(|w| w.ends_with(".toml")).expect("a pipeline file");
    let loaded = pipeline_spec::load_pipeline(&root().join(pipeline), &mpf::node_kinds(), &Default::default()).unwrap();
    let packages = build_demo_packages();
    assert!(packages.iter().any(|p| p == "mpf"), "{packages:?}");
    for node in &loaded.nodes {
        // Every node binary is its package's name.
        assert!(
            packages.contains(&node.binary),
            "`cargo build-demo` does not build `{}` (node `{}`)",
            node.binary,
            node.id
        );
    }
    // The heavy builds the demo never runs stay out of it.
    for heavy in ["mpf-zenoh-link", "mpf-lsl", "mpf-bench", "mpf-python", "mpf-integration-tests"] {
        assert!(!packages.iter().any(|p| p == heavy), "`cargo build-demo` builds {heavy}, which the demo does not run");
    }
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

/// The `mpf ...` commands of a text: continuation lines joined, comments and placeholders
/// (`<run>`) left out, split into words.
fn commands_in(text: &str, prefixes: &[&str]) -> Vec<Vec<String>> {
    let mut found = Vec::new();
    let mut pending: Option<String> = None;
    for line in text.lines() {
        let line = line.trim();
        let joined = match pending.take() {
            Some(head) => format!("{head} {line}"),
            None => match prefixes.iter().find_map(|p| line.strip_prefix(p)) {
                Some(rest) => format!("mpf {rest}"),
                None => continue,
            },
        };
        if let Some(head) = joined.strip_suffix('\\') {
            pending = Some(head.trim().to_string());
            continue;
        }
        // A trailing `&` runs it in the background: the shell's, not mpf's.
        let command = joined.split(" #").next().unwrap_or_default().trim().trim_end_matches('&');
        if command.contains('<') || command.contains('[') || command.contains("...") {
            continue; // a pattern with placeholders, not a command
        }
        found.push(command.split_whitespace().map(String::from).collect());
    }
    found
}

fn assert_parses(words: &[String], source: &str) {
    if let Err(e) = <mpf::Cli as clap::Parser>::try_parse_from(words) {
        panic!("{source}: `{}` does not parse:\n{e}", words.join(" "));
    }
    // A shipped pipeline an example names must be one that ships.
    for word in words.iter().filter(|w| w.starts_with("pipelines/") && w.ends_with(".toml")) {
        assert!(root().join(word).is_file(), "{source}: `{}` names {word}, which does not exist", words.join(" "));
    }
}

#[test]
fn every_readme_command_parses() {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let code: String = readme
        .split("```")
        .enumerate()
        .filter(|(i, _)| i % 2 == 1)
        .map(|(_, block)| block)
        .collect::<Vec<_>>()
        .join("\n");
    let commands = commands_in(&code, &["target/release/mpf ", "mpf "]);
    assert!(commands.len() >= 15, "{} commands", commands.len());
    for words in commands {
        assert_parses(&words, "README.md");
    }
}

#[test]
fn every_command_is_one_line_of_mpf_help() {
    // As cargo and git do: the detail belongs in `mpf <command> --help`.
    let mut command = mpf::Cli::command();
    command.build();
    for sub in command.get_subcommands() {
        let about = sub.get_about().map(|a| a.to_string()).unwrap_or_default();
        assert!(!about.is_empty(), "`mpf {}` has no summary", sub.get_name());
        assert!(
            !about.contains('\n') && about.len() <= 90,
            "`mpf {}`'s summary in `mpf --help` is {} characters; keep it to one line: {about}",
            sub.get_name(),
            about.len()
        );
    }
}

#[test]
fn every_help_example_parses() {
    let mut command = mpf::Cli::command();
    command.build();
    let mut checked = 0;
    for sub in command.get_subcommands_mut() {
        let help = sub.render_long_help().to_string();
        for words in commands_in(&help, &["mpf "]) {
            assert_parses(&words, &format!("mpf {} --help", sub.get_name()));
            checked += 1;
        }
    }
    assert!(checked >= 15, "{checked} examples");
}
