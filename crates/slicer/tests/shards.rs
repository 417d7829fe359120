//! Prints sharded across machines: shards run as separate processes through the four steps
//! (shard, decide, finish, merge), cut anywhere, give the bytes of a one-process run; the
//! Slurm script does the same from its task index; shards of different runs, overlaps, gaps,
//! tampered files and outputs onto a shard are refused by name. (`.ci/slurm` runs the same
//! on a real Slurm.)

mod common;
use common::*;

use std::path::Path;
use std::process::{Command, Output};

fn ok(o: Output) {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

fn model() -> String {
    root()
        .join("assets/spot.obj")
        .to_string_lossy()
        .into_owned()
}

/// Runs the four steps over shards cut at `cuts` (slice indices, 0 and the count included):
/// each shard, `decide`, each `finish`, `merge`; returns the merged directory.
fn four_steps(
    d: &Path,
    name: &str,
    args: &[&str],
    cuts: &[usize],
    sl1: bool,
) -> std::path::PathBuf {
    let p = |n: String| d.join(n).to_string_lossy().into_owned();
    let m = model();
    let mut raw = Vec::new();
    for k in 0..cuts.len() - 1 {
        let range = format!("{}..{}", cuts[k], cuts[k + 1]);
        let out = p(format!("{name}-raw{k}"));
        let mut a: Vec<&str> = vec![m.as_str()];
        a.extend(args);
        if sl1 {
            a.extend(["--sl1", "x.sl1"]);
        }
        a.extend(["--slices", &range, "-o", &out]);
        ok(slicer(&a));
        raw.push(out);
    }
    let dec = p(format!("{name}-decisions.json"));
    let mut a = vec!["decide", "-q", "-o", &dec];
    a.extend(raw.iter().map(|s| s.as_str()));
    ok(slicer(&a));
    let mut fin = Vec::new();
    for (k, r) in raw.iter().enumerate() {
        let out = p(format!("{name}-fin{k}"));
        ok(slicer(&["finish", r, "-q", "-d", &dec, "-o", &out]));
        fin.push(out);
    }
    let merged = p(format!("{name}-merged"));
    let arch = p(format!("{name}-merged.sl1"));
    let mut a = vec!["merge", "-q", "-o", &merged];
    if sl1 {
        a.extend(["--sl1", &arch]);
    }
    fin.reverse(); // any order
    a.extend(fin.iter().map(|s| s.as_str()));
    ok(slicer(&a));
    d.join(format!("{name}-merged"))
}

fn same(a: &Path, b: &Path) {
    let (x, y) = (files(a), files(b));
    assert_eq!(
        x.iter().map(|f| &f.0).collect::<Vec<_>>(),
        y.iter().map(|f| &f.0).collect::<Vec<_>>()
    );
    for (x, y) in x.iter().zip(&y) {
        assert!(x == y, "{} differs", x.0);
    }
}

/// The spans of a decisions file: (kind, top, bottom).
fn spans(path: &Path) -> Vec<(String, usize, usize)> {
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap();
    v["held"]["spans"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| {
            (
                s["kind"].as_str().unwrap().to_string(),
                s["top"].as_u64().unwrap() as usize,
                s["bottom"].as_u64().unwrap() as usize,
            )
        })
        .collect()
}

/// A support span and a pillar span away from the stack's ends, from a one-shard run's
/// decisions: (support top, support bottom, pillar top).
fn cuts_of(decisions: &Path, total: usize) -> (usize, usize, usize) {
    let spans = spans(decisions);
    let pillar = spans
        .iter()
        .find(|s| s.0 == "pillar" && s.1 > 2 && s.1 + 3 < total);
    let support = spans
        .iter()
        .filter(|s| s.0 == "support" && s.2 > 1 && s.1 > s.2 + 2 && s.1 + 2 < total)
        .max_by_key(|s| s.1 - s.2);
    let (Some(pillar), Some(support)) = (pillar, support) else {
        panic!("spot has a pillar and a support: {spans:?}")
    };
    (support.1, support.2, pillar.1)
}

fn slices_in(dir: &Path) -> usize {
    files(dir)
        .iter()
        .filter(|f| f.0.starts_with("slice_"))
        .count()
}

#[test]
fn shards_cut_anywhere_give_the_bytes_of_one_run() {
    let d = tmp("shards-cuts");
    let p = |n: &str| d.join(n).to_string_lossy().into_owned();
    let m = model();
    // With supports (the default for spot) and pillars under the foam's islands.
    let args = ["--layer-height", "0.5", "--pixel-size", "0.2", "-q"];
    let one_dir = p("one");
    ok(slicer(
        &[&[m.as_str()][..], &args, &["-o", &one_dir]].concat(),
    ));
    let total = slices_in(&d.join("one"));
    // One shard: its decisions say where columns start and end.
    same(
        &d.join("one"),
        &four_steps(&d, "n1", &args, &[0, total], false),
    );
    let (top, bottom, pillar) = cuts_of(&d.join("n1-decisions.json"), total);
    // Two shards cut at an island's first layer (the layer above its pillar's top).
    let island = pillar + 1;
    same(
        &d.join("one"),
        &four_steps(&d, "n2", &args, &[0, island, total], false),
    );
    // Three cut at a support's first and last layers: it starts in the top shard's bottom
    // layer and ends in the bottom shard's top layer.
    same(
        &d.join("one"),
        &four_steps(&d, "n3", &args, &[0, bottom + 1, top + 1, total], false),
    );
    // Seven of about equal work (--shard K/7), through the Slurm script's shard step with
    // the variables Slurm sets, and merged from the raw shards in one go (`merge` decides
    // and finishes them itself).
    let script = root().join("examples/slurm/slice.sbatch");
    for task in 0..7 {
        let o = Command::new("bash")
            .arg(&script)
            .args([&["shard", m.as_str()][..], &args[..4]].concat())
            .env("SLURM_ARRAY_TASK_ID", (task + 10).to_string())
            .env("SLURM_ARRAY_TASK_MIN", "10")
            .env("SLURM_ARRAY_TASK_MAX", "16")
            .env("SLICER", env!("CARGO_BIN_EXE_slicer"))
            .env("SHARDS", p("slurm"))
            .output()
            .unwrap();
        ok(o);
    }
    let raw: Vec<String> = (0..7).map(|k| p(&format!("slurm/raw-{k}"))).collect();
    let n7 = p("n7");
    ok(slicer(
        &[
            &["merge", "-q", "-o", n7.as_str()][..],
            &raw.iter().map(|s| s.as_str()).collect::<Vec<_>>(),
        ]
        .concat(),
    ));
    same(&d.join("one"), &d.join("n7"));
    // Seven shards are cut by work, not by count: the shards' ranges differ.
    let ranges: Vec<usize> = raw
        .iter()
        .map(|r| {
            let v: serde_json::Value =
                serde_json::from_slice(&std::fs::read(Path::new(r).join("shard.json")).unwrap())
                    .unwrap();
            (v["range"][1].as_u64().unwrap() - v["range"][0].as_u64().unwrap()) as usize
        })
        .collect();
    assert_eq!(ranges.iter().sum::<usize>(), total);
    assert!(ranges.iter().max() > ranges.iter().min(), "{ranges:?}");
    // On a printer's grid with its SL1 archive, cut through a support's first and last
    // layers: the same stack and archive.
    let sl1 = ["--layer-height", "1", "-q"];
    let (one_sl1, one_sl1_dir) = (p("one.sl1"), p("one-sl1"));
    ok(slicer(
        &[
            &[m.as_str()][..],
            &sl1,
            &["--sl1", &one_sl1, "-o", &one_sl1_dir],
        ]
        .concat(),
    ));
    let total = slices_in(&d.join("one-sl1"));
    same(
        &d.join("one-sl1"),
        &four_steps(&d, "a1", &sl1, &[0, total], true),
    );
    let (top, bottom, _) = cuts_of(&d.join("a1-decisions.json"), total);
    same(
        &d.join("one-sl1"),
        &four_steps(&d, "a3", &sl1, &[0, bottom, top + 1, total], true),
    );
    for n in ["a1", "a3"] {
        assert!(
            std::fs::read(d.join("one.sl1")).unwrap()
                == std::fs::read(d.join(format!("{n}-merged.sl1"))).unwrap(),
            "the archive of {n} differs"
        );
    }
    // Bottom-up island dropping: cut anywhere, the same bytes too.
    let drop = [
        "--layer-height",
        "0.5",
        "--pixel-size",
        "0.2",
        "-q",
        "--islands",
        "drop",
    ];
    let one_drop = p("one-drop");
    ok(slicer(
        &[&[m.as_str()][..], &drop, &["-o", &one_drop]].concat(),
    ));
    let total = slices_in(&d.join("one-drop"));
    for (name, cuts) in [
        ("d2", vec![0, total / 2, total]),
        ("d3", vec![0, 1, total / 3, total]),
    ] {
        same(
            &d.join("one-drop"),
            &four_steps(&d, name, &drop, &cuts, false),
        );
    }
}

/// A refusal: non-zero exit, the message names `says`, and no output directory appears.
fn refused(o: Output, says: &str, out: &Path) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "ran: {err}");
    assert!(err.contains(says), "{says:?} not in: {err}");
    assert!(!out.exists(), "{} was written", out.display());
}

#[test]
fn shards_of_other_runs_overlaps_gaps_and_bad_ranges_are_refused_by_name() {
    let d = tmp("shards-refused");
    let p = |n: &str| d.join(n).to_string_lossy().into_owned();
    let m = model();
    let quick = ["--layer-height", "5", "-q", "--infill", "solid"];
    let shard = |range: &str, name: &str, extra: &[&str]| {
        ok(slicer(
            &[
                &[m.as_str()][..],
                &quick,
                extra,
                &["--slices", range, "-o", &p(name)],
            ]
            .concat(),
        ))
    };
    shard("0..5", "a", &[]);
    shard("5..13", "b", &[]);
    shard("3..8", "c", &[]);
    shard("5..13", "other", &["--seed", "2"]);
    let out = d.join("m");
    refused(
        slicer(&["merge", &p("a"), &p("other"), "-o", &p("m")]),
        "other",
        &out,
    );
    refused(
        slicer(&["merge", &p("a"), &p("c"), &p("b"), "-o", &p("m")]),
        "overlaps",
        &out,
    );
    refused(
        slicer(&["merge", &p("b"), "-o", &p("m")]),
        "slices 0..5 are in no shard",
        &out,
    );
    refused(
        slicer(&["merge", &p("a"), "-o", &p("m")]),
        "slices 5..13 are in no shard",
        &out,
    );
    // Bad input: out of range, reversed, an empty or foreign directory.
    refused(
        slicer(
            &[
                &[m.as_str()][..],
                &quick,
                &["--slices", "0..400", "-o", &p("m")],
            ]
            .concat(),
        ),
        "the run has 13 slices",
        &out,
    );
    refused(
        slicer(
            &[
                &[m.as_str()][..],
                &quick,
                &["--slices", "6..2", "-o", &p("m")],
            ]
            .concat(),
        ),
        "empty or reversed",
        &out,
    );
    std::fs::create_dir_all(d.join("empty")).unwrap();
    refused(
        slicer(&["merge", &p("empty"), "-o", &p("m")]),
        "is not a shard",
        &out,
    );
    refused(
        slicer(&[
            "merge",
            root().join("assets").to_str().unwrap(),
            "-o",
            &p("m"),
        ]),
        "is not a shard",
        &out,
    );
    refused(
        slicer(&[
            "merge",
            &p("a"),
            &p("b"),
            "-o",
            &p("m"),
            "--sl1",
            &p("m.sl1"),
        ]),
        "not sliced for a printer",
        &out,
    );
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
    }
}

/// A refusal that names `says`, leaving `kept` as it was.
fn refused_keeping(o: Output, says: &str, kept: &Path) {
    let before = files(kept);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "ran: {err}");
    assert!(err.contains(says), "{says:?} not in: {err}");
    assert!(files(kept) == before, "{} changed", kept.display());
}

#[test]
fn a_tampered_shard_or_an_output_onto_a_shard_is_refused_by_name() {
    let d = tmp("shards-tampered");
    let p = |n: &str| d.join(n).to_string_lossy().into_owned();
    let m = model();
    let quick = ["--layer-height", "5", "-q", "--infill", "solid"];
    for (range, name) in [("0..6", "a"), ("6..13", "b")] {
        ok(slicer(
            &[
                &[m.as_str()][..],
                &quick,
                &["--slices", range, "-o", &p(name)],
            ]
            .concat(),
        ));
    }
    let a = d.join("a");
    let before = files(&a);
    // Outputs onto, inside or around an input shard: refused, the shard intact.
    refused_keeping(
        slicer(&["decide", &p("a"), &p("b"), "-o", &p("a")]),
        "is the input shard",
        &a,
    );
    refused_keeping(
        slicer(&["decide", &p("a"), &p("b"), "-o", &p("a/decisions.json")]),
        "lies inside the input shard",
        &a,
    );
    refused_keeping(
        slicer(&["merge", &p("a"), &p("b"), "-o", &p("b")]),
        "is the input shard",
        &a,
    );
    refused_keeping(
        slicer(&["merge", &p("a"), &p("b"), "-o", &p("a/out")]),
        "lies inside",
        &a,
    );
    refused_keeping(
        slicer(&["merge", &p("a"), &p("b"), "-o", d.to_str().unwrap()]),
        "holds the input shard",
        &a,
    );
    // Through a symbolic link and `..` after it (the kernel follows the link first).
    std::fs::create_dir_all(d.join("deep/x")).unwrap();
    std::os::unix::fs::symlink(d.join("deep/x"), d.join("l")).unwrap();
    refused_keeping(
        slicer(&["merge", &p("a"), &p("b"), "-o", &p("l/../../a")]),
        "is the input shard",
        &a,
    );
    // Through `..` and a directory that does not exist yet.
    refused_keeping(
        slicer(&["merge", &p("a"), &p("b"), "-o", &p("new/../a/sub")]),
        "lies inside the input shard",
        &a,
    );
    refused_keeping(
        slicer(&["finish", &p("a"), "-d", &p("x.json"), "-o", &p("a")]),
        "is the input shard",
        &a,
    );
    assert!(files(&a) == before);
    ok(slicer(&[
        "decide",
        "-q",
        &p("a"),
        &p("b"),
        "-o",
        &p("dec.json"),
    ]));
    // A manifest that names a file outside its shard: refused, not followed (merge decides
    // and finishes raw shards itself; `finish` would first refuse decisions of other shards).
    copy_dir(&a, &d.join("a-escape"));
    let m_path = d.join("a-escape/shard.json");
    let mut v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&m_path).unwrap()).unwrap();
    let mut evil = v["files"][0].clone();
    evil["name"] = "../b/shard.json".into();
    v["files"].as_array_mut().unwrap().push(evil);
    v["infill_files"] = serde_json::json!(["../b/shard.json"]);
    std::fs::write(&m_path, serde_json::to_vec(&v).unwrap()).unwrap();
    refused(
        slicer(&["merge", &p("a-escape"), &p("b"), "-o", &p("f-escape")]),
        "is not a file name of the shard's own",
        &d.join("f-escape"),
    );
    // A summary edited: decide names it.
    copy_dir(&a, &d.join("a-edited"));
    let s = d.join("a-edited/summary.json");
    let mut bytes = std::fs::read(&s).unwrap();
    let k = bytes.iter().position(|&c| c == b'1').unwrap();
    bytes[k] = b'2';
    std::fs::write(&s, bytes).unwrap();
    refused(
        slicer(&["decide", &p("a-edited"), &p("b"), "-o", &p("dec2.json")]),
        "a-edited/summary.json: differs from what its shard wrote",
        &d.join("dec2.json"),
    );
    // A raw layer replaced by its neighbour: finish names it.
    copy_dir(&a, &d.join("a-swapped"));
    std::fs::copy(d.join("a/raw_00003.png"), d.join("a-swapped/raw_00002.png")).unwrap();
    refused(
        slicer(&[
            "finish",
            &p("a-swapped"),
            "-d",
            &p("dec.json"),
            "-o",
            &p("fa-swapped"),
        ]),
        "a-swapped/raw_00002.png: ",
        &d.join("fa-swapped"),
    );
    // A shard whose decisions are of another run, or who was not decided for.
    ok(slicer(
        &[
            &[m.as_str()][..],
            &quick,
            &["--seed", "3", "--slices", "0..6", "-o", &p("other")],
        ]
        .concat(),
    ));
    refused(
        slicer(&[
            "finish",
            &p("other"),
            "-d",
            &p("dec.json"),
            "-o",
            &p("f-other"),
        ]),
        "other model or options",
        &d.join("f-other"),
    );
    ok(slicer(&[
        "finish",
        &p("a"),
        "-q",
        "-d",
        &p("dec.json"),
        "-o",
        &p("fa"),
    ]));
    ok(slicer(&[
        "finish",
        &p("b"),
        "-q",
        "-d",
        &p("dec.json"),
        "-o",
        &p("fb"),
    ]));
    // A final slice truncated: merge names it.
    copy_dir(&d.join("fa"), &d.join("fa-cut"));
    let f = d.join("fa-cut/slice_00001.png");
    let bytes = std::fs::read(&f).unwrap();
    std::fs::write(&f, &bytes[..bytes.len() / 2]).unwrap();
    refused(
        slicer(&["merge", &p("fa-cut"), &p("fb"), "-o", &p("m")]),
        "fa-cut/slice_00001.png: ",
        &d.join("m"),
    );
    // A half-written shard (what a killed step leaves: no manifest) is no shard.
    copy_dir(&d.join("fa"), &d.join(".fa.partial-1"));
    std::fs::remove_file(d.join(".fa.partial-1/finished.json")).unwrap();
    refused(
        slicer(&["merge", &p(".fa.partial-1"), &p("fb"), "-o", &p("m")]),
        "is not a shard",
        &d.join("m"),
    );
    ok(slicer(&["merge", "-q", &p("fb"), &p("fa"), "-o", &p("m")]));
}
