//! The `mpf` Python package as a researcher gets it: a wheel built by maturin and installed
//! into a fresh venv, and `pip install ./python` from the checkout; then its pytest suite, with
//! a recording of the prediction graph to match the node's answers bit for bit, and the
//! README's "From Python" example. Needs maturin (tests/python/requirements.txt) and PyPI for
//! the venvs' packages.

use mpf_integration_tests::{bin_dir, mpf, run_id, without_this_tests_cargo_env, workspace_root, Running, Scratch};
use std::path::Path;
use std::process::{Command, Output};
use std::time::Duration;

fn ok(out: Output, what: &str) -> Output {
    assert!(
        out.status.success(),
        "{what} failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// A command that builds the extension into the test run's own target directory, reusing what
/// `cargo test` compiled.
fn building(program: &Path) -> Command {
    let mut command = Command::new(program);
    command.current_dir(workspace_root()).env("CARGO_TARGET_DIR", bin_dir().parent().expect("target/<profile>"));
    without_this_tests_cargo_env(&mut command);
    command
}

fn venv(dir: &Path, packages: &[&str]) -> std::path::PathBuf {
    ok(Command::new("python3").args(["-m", "venv"]).arg(dir).output().unwrap(), "python3 -m venv");
    if !packages.is_empty() {
        let pip = dir.join("bin/pip");
        ok(Command::new(&pip).args(["install", "-q"]).args(packages).output().unwrap(), "pip install");
    }
    dir.join("bin/python")
}

/// The ```python blocks of the README section headed `heading`.
fn readme_python(heading: &str) -> String {
    let readme = std::fs::read_to_string(workspace_root().join("README.md")).unwrap();
    let section = readme.split(&format!("\n## {heading}\n")).nth(1).expect("the README has the section");
    let section = section.split("\n## ").next().unwrap();
    let blocks: Vec<&str> = section.split("```python\n").skip(1).map(|b| b.split("```").next().unwrap()).collect();
    assert!(!blocks.is_empty(), "`{heading}` has a python example");
    blocks.join("\n")
}

#[test]
fn the_python_package_installs_from_a_wheel_and_from_the_checkout_and_its_tests_pass() {
    let scratch = Scratch::new("pypkg");
    // The node's own answers to a recorded take, for the bit-for-bit comparison.
    let predictions = scratch.path.join("predictions.mcap");
    let mut run = mpf(&scratch.path.join("runs"));
    run.args(["run", "pipelines/replay.toml", "--run-id", &run_id("pypkg"), "--set", "source.config.speed=0"]);
    run.arg("--set").arg(format!("logger.config.file={}", predictions.display()));
    ok(Running::spawn(run).wait(Duration::from_secs(300)), "the replay");

    // A session without annotations and its protocol, labelled by `mpf annotate`: the package's
    // `annotate` must label it the same.
    let (raw, protocol, annotated) =
        (scratch.path.join("raw.mcap"), scratch.path.join("raw.protocol.toml"), scratch.path.join("annotated.mcap"));
    let mut synth = mpf(&scratch.path.join("runs"));
    synth.args(["synth", "--seed", "4", "--trials", "16", "--objects", "mug,banana", "--no-annotations", "--out"]);
    synth.arg(&raw).arg("--protocol-out").arg(&protocol);
    ok(synth.output().unwrap(), "mpf synth");
    let mut annotate = mpf(&scratch.path.join("runs"));
    annotate.arg("annotate").arg(&raw).arg("--protocol").arg(&protocol).arg("--out").arg(&annotated);
    ok(annotate.output().unwrap(), "mpf annotate");

    let wheels = scratch.path.join("wheels");
    let mut build = building(Path::new("python3"));
    build.args(["-m", "maturin", "build", "--profile", "dev", "-m", "python/Cargo.toml", "-o"]).arg(&wheels);
    ok(build.output().unwrap(), "maturin build (pip install -r tests/python/requirements.txt installs maturin)");
    let wheel = std::fs::read_dir(&wheels)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .find(|p| p.extension().is_some_and(|e| e == "whl"));
    let wheel = wheel.expect("maturin wrote a wheel").display().to_string();
    assert!(wheel.contains("abi3"), "{wheel}: an abi3 wheel, for every CPython >= 3.9");
    // The licence travels with the wheel: its expression and both texts.
    let script = "import sys, zipfile; z = zipfile.ZipFile(sys.argv[1]); n = z.namelist(); \
                  m = z.read([x for x in n if x.endswith('METADATA')][0]).decode(); \
                  assert 'License-Expression: MIT OR Apache-2.0' in m, m; \
                  assert any(x.endswith('licenses/LICENSE-MIT') for x in n) and any(x.endswith('licenses/LICENSE-APACHE') for x in n), n";
    ok(Command::new("python3").args(["-c", script, &wheel]).output().unwrap(), "the wheel's licence");

    let python = venv(&scratch.path.join("venv"), &[&wheel, "pytest", "mcap==1.6.0", "pandas", "protobuf>=5.26,<7"]);
    let mut pytest = Command::new(&python);
    pytest.current_dir(workspace_root()).args(["-m", "pytest", "-q", "python/tests"]);
    pytest.env("MPF_PREDICTIONS_MCAP", &predictions);
    pytest.env("MPF_RAW_SESSION", &raw).env("MPF_RAW_PROTOCOL", &protocol).env("MPF_ANNOTATED", &annotated);
    let out = ok(pytest.output().unwrap(), "pytest python/tests");
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(said.contains("passed") && !said.contains("skipped"), "{said}");

    // The README's example, as a researcher pastes it.
    let example = scratch.path.join("readme_example.py");
    std::fs::write(&example, readme_python("From Python")).unwrap();
    let mut paste = Command::new(&python);
    paste.current_dir(workspace_root()).arg(&example);
    ok(paste.output().unwrap(), "the README's From Python example");

    // From the checkout, as the README says (a dev profile, to reuse this run's build).
    let from_checkout = scratch.path.join("venv-checkout");
    let python = venv(&from_checkout, &[]);
    let mut install = building(&from_checkout.join("bin/pip"));
    install.args(["install", "-q", "./python"]).env("MATURIN_PEP517_ARGS", "--profile dev");
    ok(install.output().unwrap(), "pip install ./python");
    let mut check = Command::new(&python);
    check.current_dir(workspace_root());
    check.args(["-c", "import mpf; print(mpf.Model.load('models/mpfnet-7d-k100.safetensors'))"]);
    let out = ok(check.output().unwrap(), "import mpf from the checkout's install");
    assert!(String::from_utf8_lossy(&out.stdout).contains("Model("));
}
