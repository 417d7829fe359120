//! The README's two fresh-machine commands stay true: the test command is what CI runs, and
//! the main job's model is embedded.

#[test]
fn ci_runs_the_readme_test_command_and_the_main_model_exists() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    let ci = std::fs::read_to_string(root.join(".ci/run")).unwrap();
    let test_cmd = readme
        .lines()
        .find(|l| l.contains("cargo test"))
        .expect("README has a test command")
        .trim();
    assert!(
        ci.lines().any(|l| l.trim() == test_cmd),
        ".ci/run does not run {test_cmd:?}"
    );
    let main_cmd = readme
        .lines()
        .find(|l| l.contains("cargo run") && l.contains("slicer"))
        .expect("README has the main command");
    let model = main_cmd.split_whitespace().last().unwrap();
    assert!(
        root.join(model).exists(),
        "README's model {model} is not in the repository"
    );
}
