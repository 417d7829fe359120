//! What the slicer's test files share: the embedded models, a fresh temporary directory, the
//! binary.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

/// The embedded models (`assets/`).
pub fn assets() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets")
}

/// The workspace root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// A fresh, empty temporary directory for this test process and `name`.
pub fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("trabecula-slicer-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs the `slicer` binary.
pub fn slicer(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_slicer"))
        .args(args)
        .output()
        .unwrap()
}

/// Slices `model` into `dir` through the library, quietly, with these options.
pub fn run(model: &Path, dir: &Path, extra: &[&str]) -> slicer::Summary {
    let mut a = vec![model.to_str().unwrap(), "-q", "-o", dir.to_str().unwrap()];
    a.extend(extra);
    slicer::run(&slicer::Args::from_args(a).unwrap()).unwrap()
}

/// Every file of a directory but `run.json` (timings), with its bytes, by name.
pub fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap())
        .filter(|e| e.file_name() != "run.json")
        .map(|e| {
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}

/// `slicer MODEL --infill INFILL ARGS -o DIR` fails with `says` in its error and leaves no
/// `DIR` behind.
pub fn assert_refused(model: &str, infill: &str, args: &[&str], says: &str) {
    let dir = tmp(&format!("{infill}-bad"));
    let _ = std::fs::remove_dir_all(&dir);
    let mut a = vec![model, "--infill", infill, "-o", dir.to_str().unwrap()];
    a.extend(args);
    let out = slicer(&a);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains(says),
        "{args:?}: {err}"
    );
    assert!(!dir.exists(), "{args:?} wrote {}", dir.display());
}

/// Whether a GPU adapter (hardware or lavapipe) is here to compare against; with
/// `REQUIRE_GPU` set, its absence fails the test instead.
pub fn gpu_here() -> bool {
    let required = std::env::var_os("REQUIRE_GPU").is_some_and(|v| v != "0");
    match geom::gpu::Gpu::get() {
        Ok(_) => true,
        Err(e) => {
            assert!(!required, "REQUIRE_GPU is set: {e}");
            eprintln!("no GPU here ({e}): the GPU path is not compared");
            false
        }
    }
}

/// Slices `model` with `args` on the CPU and with `--gpu` (into `dir/cpu`, `dir/gpu`), checks
/// that the GPU path ran, and asserts the two stacks' PNGs are the same bytes.
pub fn assert_gpu_gives_cpu_bytes(model: &Path, dir: &Path, args: &[&str]) {
    let cpu = run(model, &dir.join("cpu"), args).manifest;
    let gpu = run(model, &dir.join("gpu"), &[args, &["--gpu"]].concat()).manifest;
    let run_json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("gpu/run.json")).unwrap()).unwrap();
    assert!(run_json["gpu"].is_string(), "the GPU path did not run");
    assert_eq!(cpu.slices, gpu.slices);
    for i in 0..cpu.slices {
        let name = format!("slice_{i:05}.png");
        assert!(
            std::fs::read(dir.join("cpu").join(&name)).unwrap()
                == std::fs::read(dir.join("gpu").join(&name)).unwrap(),
            "slice {i} differs"
        );
    }
}
