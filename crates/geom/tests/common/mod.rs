//! Test models: the embedded ones in `assets/`, and `../shared/models/` when it is there
//! (it is on CI; a user's fresh clone may lack it, and those tests then say they skip it).
#![allow(dead_code)]

use std::path::{Path, PathBuf};

pub struct Model {
    pub name: String,
    pub files: Vec<PathBuf>,
    pub volume: f64,
    pub area: f64,
}

/// The workspace root (these tests live in crates/geom/tests).
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

pub fn shared_models() -> Option<PathBuf> {
    let p = root().join("../shared/models");
    if p.join("MODELS.jsonl").exists() {
        Some(p)
    } else {
        eprintln!("note: ../shared/models is absent: testing the embedded models in assets/ only");
        None
    }
}

fn read_index(dir: &Path, files_dir: &Path) -> Vec<(serde_json::Value, Vec<PathBuf>)> {
    let text = std::fs::read_to_string(dir.join("MODELS.jsonl")).unwrap();
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .map(|v| {
            let name = v["name"]
                .as_str()
                .unwrap()
                .split(' ')
                .next()
                .unwrap()
                .to_string();
            let files = match v["formats"].as_array() {
                Some(f) => f
                    .iter()
                    .map(|e| files_dir.join(format!("{name}.{}", e.as_str().unwrap())))
                    .collect(),
                None => vec![],
            };
            (v, files)
        })
        .collect()
}

/// Every good model: the embedded ones, then the shared ones.
pub fn good_models() -> Vec<Model> {
    let mut out = Vec::new();
    let mut add = |dir: &Path, files_dir: &Path| {
        for (v, files) in read_index(dir, files_dir) {
            if v["broken"].as_bool() == Some(true) {
                continue;
            }
            out.push(Model {
                name: v["name"].as_str().unwrap().to_string(),
                files,
                volume: v["volume_mm3"].as_f64().unwrap(),
                area: v["area_mm2"].as_f64().unwrap(),
            });
        }
    };
    add(&root().join("assets"), &root().join("assets"));
    if let Some(s) = shared_models() {
        add(&s, &s.join("good"));
    }
    out
}

/// A small deterministic generator (xorshift64*), so the random tests repeat exactly.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }
}
