//! Frame3DD's example files against their published `.out` results. The files are GPL and
//! stay in ../shared/reference/frame3dd/ (not copied here); without that folder the test says
//! so and checks nothing else.

use fem::frame3dd::Frame3dd;
use std::path::Path;

/// Rows of a `.out` table: (node, 6 values).
type Rows = Vec<(usize, [f64; 6])>;

/// Per load case: node displacement rows and reaction rows of a `.out` file.
fn parse_out(text: &str) -> Vec<(Rows, Rows)> {
    let body = text
        .split("E L A S T I C   S T I F F N E S S")
        .nth(1)
        .expect("results section");
    let body = body.split("M O D A L").next().unwrap();
    body.split("L O A D   C A S E")
        .skip(1)
        .map(|case| {
            let table = |head: &str| -> Rows {
                let Some(rest) = case.split(head).nth(1) else {
                    return vec![];
                };
                rest.lines()
                    .skip(2)
                    .map_while(|l| {
                        let t: Vec<&str> = l.split_whitespace().collect();
                        if t.len() != 7 {
                            return None;
                        }
                        let n = t[0].parse::<usize>().ok()?;
                        let v: Vec<f64> = t[1..]
                            .iter()
                            .map(|x| x.parse::<f64>())
                            .collect::<Result<_, _>>()
                            .ok()?;
                        Some((n - 1, [v[0], v[1], v[2], v[3], v[4], v[5]]))
                    })
                    .collect()
            };
            (
                table("N O D E   D I S P L A C E M E N T S"),
                table("R E A C T I O N S"),
            )
        })
        .collect()
}

/// Worst error of `got` against the published table, each relative to the largest magnitude of
/// that component in the load case. The table is printed to 2·`half_unit` (6 decimals for
/// displacements, 3 for reactions): the part of an error within that rounding is not ours.
fn worst(published: &[(usize, [f64; 6])], half_unit: f64, got: impl Fn(usize) -> [f64; 6]) -> f64 {
    let mut w = 0.0f64;
    for a in 0..6 {
        let scale = published
            .iter()
            .map(|(_, v)| v[a].abs())
            .fold(0.0, f64::max);
        if scale == 0.0 {
            continue;
        }
        for (n, v) in published {
            w = w.max(((got(*n)[a] - v[a]).abs() - half_unit).max(0.0) / scale);
        }
    }
    w
}

fn check(name: &str, tol: f64) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/reference/frame3dd");
    if !dir.exists() {
        eprintln!("note: ../shared/reference/frame3dd is absent: Frame3DD {name} not checked");
        return;
    }
    let f = Frame3dd::parse(&std::fs::read_to_string(dir.join(format!("{name}.3dd"))).unwrap())
        .unwrap();
    let results = f.solve().unwrap();
    let published = parse_out(&std::fs::read_to_string(dir.join(format!("{name}.out"))).unwrap());
    assert_eq!(published.len(), results.len(), "{name}: load cases");
    for (c, ((disp, reac), r)) in published.iter().zip(&results).enumerate() {
        // Frame3DD lists the nodes that are not fully restrained.
        let moving = f
            .restraints
            .iter()
            .filter(|r| !r.iter().all(|&x| x))
            .count();
        assert_eq!(
            disp.len(),
            moving,
            "{name} case {}: displacement rows",
            c + 1
        );
        let wd = worst(disp, 0.5e-6, |n| r.displacements[n]);
        let wr = worst(reac, 0.5e-3, |n| {
            r.reactions
                .iter()
                .find(|(j, _)| *j == n)
                .map_or([0.0; 6], |x| x.1)
        });
        eprintln!(
            "{name} case {}: displacements {wd:.2e}, reactions {wr:.2e}",
            c + 1
        );
        assert!(
            wd <= tol && wr <= tol,
            "{name} case {}: displacement error {wd:.3e}, reaction error {wr:.3e} (tolerance {tol})",
            c + 1
        );
    }
}

#[test]
fn example_a_linear_to_a_tenth_of_a_percent() {
    check("exA", 1e-3);
}

#[test]
fn example_b_shear_and_geometric_stiffness_to_one_percent() {
    check("exB", 1e-2);
}

#[test]
fn malformed_input_is_an_error_with_its_line() {
    let e = Frame3dd::parse("title\n2\n1 0 0 0 0\n2 x 0 0 0\n").unwrap_err();
    assert!(e.to_string().contains("line 4"), "{e}");
    assert!(Frame3dd::parse("title\n3\n1 0 0 0 0\n").is_err());
}

/// Random frames (roll angles, member loads, gravity, shear, geometric stiffness) against the
/// numbers Frame3DD's engine computed for them (tests/data/frame3dd_peer/README.md). With
/// Frame3DD's internal-concentrated-load convention switched on, they must agree to 1e-4 of each
/// component's largest magnitude; our default (statics) differs exactly by that convention.
#[test]
fn random_frames_match_frame3dds_engine() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/frame3dd_peer");
    for seed in [1, 5, 11, 12] {
        let mut f =
            Frame3dd::parse(&std::fs::read_to_string(dir.join(format!("seed{seed}.3dd"))).unwrap())
                .unwrap();
        f.frame3dd_member_loads = true;
        let results = f.solve().unwrap();
        let want: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join(format!("seed{seed}.json"))).unwrap(),
        )
        .unwrap();
        for (c, r) in results.iter().enumerate() {
            let table = |key: &str| -> Vec<(usize, [f64; 6])> {
                want["cases"][c][key]
                    .as_object()
                    .unwrap()
                    .iter()
                    .map(|(n, v)| {
                        (
                            n.parse::<usize>().unwrap() - 1,
                            std::array::from_fn(|a| v[a].as_f64().unwrap()),
                        )
                    })
                    .collect()
            };
            let wd = worst(&table("displacements"), 0.0, |n| r.displacements[n]);
            let wr = worst(&table("reactions"), 0.0, |n| {
                r.reactions
                    .iter()
                    .find(|(j, _)| *j == n)
                    .map_or([0.0; 6], |x| x.1)
            });
            assert!(
                wd <= 1e-4 && wr <= 1e-4,
                "seed {seed} case {}: displacements {wd:.2e}, reactions {wr:.2e}",
                c + 1
            );
        }
    }
}
