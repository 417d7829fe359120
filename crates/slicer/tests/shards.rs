//! Prints sharded across machines: shards run as separate processes, then merged, give the
//! bytes of a one-process run; the Slurm script does the same from its task index; shards
//! of different runs, overlaps and gaps are refused by name.

mod common;
use common::*;

use std::path::Path;
use std::process::{Command, Output};

fn ok(o: Output) {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

const MODEL_ARGS: [&str; 3] = ["--layer-height", "1", "-q"];

fn model() -> String {
    root()
        .join("assets/spot.obj")
        .to_string_lossy()
        .into_owned()
}

#[test]
fn three_shards_merge_to_the_bytes_of_one_run() {
    let d = tmp("shards-three");
    let p = |n: &str| d.join(n).to_string_lossy().into_owned();
    let m = model();
    // With supports (the default for spot) and an SL1 archive: the hardest case.
    ok(slicer(
        &[
            &[m.as_str()][..],
            &MODEL_ARGS,
            &["--sl1", &p("one.sl1"), "-o", &p("one")],
        ]
        .concat(),
    ));
    let total = files(&d.join("one"))
        .iter()
        .filter(|f| f.0.starts_with("slice_"))
        .count();
    let cuts = [0, total / 3, 2 * total / 3 + 1, total];
    for k in 0..3 {
        let range = format!("{}..{}", cuts[k], cuts[k + 1]);
        ok(slicer(
            &[
                &[m.as_str()][..],
                &MODEL_ARGS,
                &[
                    "--sl1",
                    &p("x.sl1"),
                    "--slices",
                    &range,
                    "-o",
                    &p(&format!("s{k}")),
                ],
            ]
            .concat(),
        ));
    }
    ok(slicer(&[
        "merge",
        &p("s2"),
        &p("s0"),
        &p("s1"),
        "-q",
        "-o",
        &p("merged"),
        "--sl1",
        &p("merged.sl1"),
    ]));
    let (a, b) = (files(&d.join("one")), files(&d.join("merged")));
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert!(x == y, "{} differs", x.0);
    }
    assert!(
        std::fs::read(d.join("one.sl1")).unwrap() == std::fs::read(d.join("merged.sl1")).unwrap(),
        "the archives differ"
    );
    // Bottom-up island dropping too.
    let drop = ["--islands", "drop"];
    ok(slicer(
        &[
            &[m.as_str()][..],
            &MODEL_ARGS,
            &drop,
            &["-o", &p("one-drop")],
        ]
        .concat(),
    ));
    for k in 0..2 {
        ok(slicer(
            &[
                &[m.as_str()][..],
                &MODEL_ARGS,
                &drop,
                &["--shard", &format!("{k}/2"), "-o", &p(&format!("d{k}"))],
            ]
            .concat(),
        ));
    }
    ok(slicer(&[
        "merge",
        &p("d0"),
        &p("d1"),
        "-q",
        "-o",
        &p("merged-drop"),
    ]));
    assert!(files(&d.join("one-drop")) == files(&d.join("merged-drop")));
}

#[test]
fn a_slurm_array_run_locally_merges_to_the_same_bytes() {
    let d = tmp("shards-slurm");
    let p = |n: &str| d.join(n).to_string_lossy().into_owned();
    let m = model();
    ok(slicer(
        &[&[m.as_str()][..], &MODEL_ARGS, &["-o", &p("one")]].concat(),
    ));
    let script = root().join("examples/slurm/slice.sbatch");
    for task in 0..3 {
        let o = Command::new("bash")
            .arg(&script)
            .arg(&m)
            .args(&MODEL_ARGS[..2])
            .env("SLURM_ARRAY_TASK_ID", task.to_string())
            .env("SLURM_ARRAY_TASK_COUNT", "3")
            .env("SLURM_ARRAY_TASK_MIN", "0")
            .env("SLURM_ARRAY_TASK_MAX", "2")
            .env("SLICER", env!("CARGO_BIN_EXE_slicer"))
            .env("SHARDS", p("shards"))
            .output()
            .unwrap();
        ok(o);
    }
    ok(slicer(&[
        "merge",
        &p("shards/shard-0"),
        &p("shards/shard-1"),
        &p("shards/shard-2"),
        "-q",
        "-o",
        &p("merged"),
    ]));
    assert!(files(&d.join("one")) == files(&d.join("merged")));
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
