//! Helpers of the viewer's tests: a temporary directory removed on drop, the repository's
//! files, the slicer's binary.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

/// A fresh directory, removed when dropped.
pub struct TempDir(pub PathBuf);

impl TempDir {
    /// A new empty directory named after `name`.
    pub fn new(name: &str) -> TempDir {
        let d = std::env::temp_dir().join(format!("viewer-test-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("temp dir");
        TempDir(d)
    }

    /// A path inside it.
    pub fn join(&self, p: &str) -> PathBuf {
        self.0.join(p)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        // Kept when the test failed, to look at.
        if std::thread::panicking() {
            eprintln!("kept {} for a look", self.0.display());
            return;
        }
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A file of the repository, from its root.
pub fn repo(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").join(p)
}

/// A file of this crate's test data.
pub fn data(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(p)
}

/// The slicer's binary beside this test's (the workspace's target directory), if built.
pub fn slicer_binary() -> Option<PathBuf> {
    let exe = std::env::current_exe().ok()?;
    let dir = exe.parent()?.parent()?;
    let p = dir.join(format!("slicer{}", std::env::consts::EXE_SUFFIX));
    p.is_file().then_some(p)
}

/// Runs the slicer's command line with `argv` (its binary when built, else its library's
/// `run`, which is all its `main` calls); Err with its message when it refuses.
pub fn slicer(argv: &[std::ffi::OsString]) -> Result<(), String> {
    match slicer_binary() {
        Some(bin) => {
            let out = std::process::Command::new(bin)
                .args(argv)
                .output()
                .map_err(|e| e.to_string())?;
            if out.status.success() {
                Ok(())
            } else {
                Err(String::from_utf8_lossy(&out.stderr).into_owned())
            }
        }
        None => {
            eprintln!("note: no slicer binary beside the tests: running slicer::run");
            let args = slicer::Args::from_args(argv.iter().cloned()).map_err(|e| e.to_string())?;
            slicer::run(&args).map(|_| ()).map_err(|e| e.to_string())
        }
    }
}
