//! The load-case format applied to voxel models.

use fem::loadcase::{LoadCase, LoadCaseError};
use fem::{Material, SolveOptions, VoxelModel, solve};

#[test]
fn a_load_case_file_reproduces_the_peer_cantilever_exactly() {
    // The peer's loads are the consistent nodal loads of a uniform end traction: exactly what
    // spreading 1 N by area over the end faces gives.
    let (nx, ny, nz) = (12, 4, 5);
    let json = format!(
        r#"{{
          "materials": [{{ "name": "peer", "E": 1000, "nu": 0.3 }}],
          "supports": [{{ "name": "wall", "region": {{ "halfspace": {{ "point": [0.5, 0, 0], "normal": [-1, 0, 0] }} }}, "fix": ["x", "y", "z"] }}],
          "loads": [{{ "name": "tip", "region": {{ "box": {{ "min": [{nx}, -1, -1], "max": [{nx}, 99, 99] }} }},
                      "facing": {{ "direction": [1, 0, 0], "angle_deg": 10 }}, "force_N": [0, 0, -1] }}]
        }}"#
    );
    let lc = LoadCase::from_json(&json, "test").unwrap();
    let mut m = VoxelModel::solid(
        [nx, ny, nz],
        1.0,
        Material::new("replaced by the load case", 1.0, 0.1),
    );
    let applied = lc.apply(&mut m).unwrap();
    assert_eq!(
        applied.supported_nodes,
        vec![("wall".to_string(), (ny + 1) * (nz + 1))]
    );
    assert_eq!(applied.loaded_faces[0].1, ny * nz);
    let reference = VoxelModel::peer_cantilever([nx, ny, nz], Material::new("peer", 1000.0, 0.3));
    assert_eq!(m.fixed, reference.fixed);
    for (a, b) in m.force.iter().zip(&reference.force) {
        assert!((a - b).abs() < 1e-15, "{a} vs {b}");
    }
    let (s1, s2) = (
        solve(&m, &SolveOptions::default()).unwrap(),
        solve(&reference, &SolveOptions::default()).unwrap(),
    );
    assert_eq!(s1.u, s2.u);
}

#[test]
fn pressure_totals_pressure_times_area_and_gravity_the_weight() {
    let lc = LoadCase::from_json(
        r#"{ "materials": [{ "name": "PLA", "E": 1200, "nu": 0.35, "density": 1.24 }],
             "gravity_m_s2": [0, 0, -9.81],
             "supports": [{ "name": "floor", "region": { "box": { "min": [-1, -1, -1], "max": [99, 99, 0] } }, "fix": ["z"] }],
             "loads": [{ "name": "top", "region": "all", "facing": { "direction": [0, 0, 1], "angle_deg": 5 }, "pressure_MPa": 0.5 }] }"#,
        "test",
    );
    let lc = lc.unwrap();
    let mut m = VoxelModel::solid([6, 4, 3], 0.5, Material::new("x", 1.0, 0.1));
    let applied = lc.apply(&mut m).unwrap();
    let (name, faces, total) = &applied.loaded_faces[0];
    assert_eq!((name.as_str(), *faces), ("top", 24));
    let area = 3.0 * 2.0; // 6 × 4 voxels of 0.5 mm
    assert!((total[2] + 0.5 * area).abs() < 1e-12 && total[0] == 0.0);
    let fz: f64 = m.force.iter().skip(2).step_by(3).sum();
    let weight = 3.0 * 2.0 * 1.5 * 1.24e-6 * 9.81; // mm³ · g/cm³ · 1e-6 → kg, · g → N
    assert!((fz + 0.5 * area + weight).abs() < 1e-12, "{fz}");
    assert_eq!(m.materials[0].name, "PLA");
}

#[test]
fn bad_load_cases_are_errors_that_name_the_region() {
    let m = VoxelModel::solid([4, 4, 4], 1.0, Material::new("x", 1.0, 0.1));
    let empty = LoadCase::from_json(
        r#"{ "supports": [{ "name": "nowhere", "region": { "sphere": { "center": [50, 50, 50], "radius": 1 } }, "fix": ["x"] }],
             "loads": [{ "name": "l", "region": "all", "force_N": [1, 0, 0] }] }"#,
        "t",
    )
    .unwrap();
    assert_eq!(
        empty.apply(&mut m.clone()),
        Err(LoadCaseError::EmptyRegion {
            what: "support",
            name: "nowhere".into()
        })
    );
    let both = LoadCase::from_json(r#"{ "loads": [{ "name": "l", "region": "all", "force_N": [1, 0, 0], "pressure_MPa": 1 }] }"#, "t").unwrap_err();
    assert!(matches!(both, LoadCaseError::Invalid { .. }), "{both}");
    let typo = LoadCase::from_json(r#"{ "suports": [] }"#, "case.json").unwrap_err();
    assert!(
        typo.to_string().contains("case.json") && typo.to_string().contains("suports"),
        "{typo}"
    );
}

#[test]
fn the_documented_example_parses() {
    let src = include_str!("../src/loadcase.rs");
    let json: String = src
        .split("```json")
        .nth(1)
        .and_then(|s| s.split("```").next())
        .unwrap()
        .lines()
        .map(|l| l.trim_start().trim_start_matches("//!"))
        .collect::<Vec<_>>()
        .join("\n");
    let lc = LoadCase::from_json(&json, "module docs").unwrap();
    assert_eq!(
        (lc.supports.len(), lc.loads.len(), lc.materials.len()),
        (1, 2, 1)
    );
}

/// What a load case says that no part can carry is refused when it is read, naming the fault
/// (issue 23's rows: a case that loads nothing, E = 1e308, a force of 1e308 N, a sphere of
/// radius −5); a case built in code is checked again when applied.
#[test]
fn a_load_case_that_loads_nothing_or_nothing_physical_is_refused_naming_why() {
    let held = r#"{ "name": "wall", "region": { "halfspace": { "point": [0, 0, 0], "normal": [-1, 0, 0] } }, "fix": ["x", "y", "z"] }"#;
    let case = |materials: &str, loads: &str| {
        format!(r#"{{ "materials": [{materials}], "supports": [{held}], "loads": [{loads}] }}"#)
    };
    let pla = r#"{ "name": "PLA", "E": 1200, "nu": 0.35 }"#;
    let load = |f: &str| format!(r#"{{ "name": "tip", "region": "all", "force_N": {f} }}"#);
    // Refused when read, or (loading nothing) when used.
    let refused = |text: String, says: &str| {
        let e = LoadCase::from_json(&text, "case.json")
            .and_then(|l| l.check())
            .unwrap_err()
            .to_string();
        assert!(e.contains(says), "{text}: {e}");
    };
    refused(case(pla, ""), "loads nothing");
    refused(case(pla, &load("[0, 0, 0]")), "loads nothing");
    refused(case(pla, &load("[0, 0, -1e-300]")), "loads nothing");
    refused(
        case(
            pla,
            r#"{ "name": "p", "region": "all", "pressure_MPa": 0 }"#,
        ),
        "loads nothing",
    );
    refused(case(pla, &load("[0, 0, -1e308]")), "at most 1e9 N");
    refused(
        case(
            r#"{ "name": "PLA", "E": 1e308, "nu": 0.35 }"#,
            &load("[0, 0, -1]"),
        ),
        "E = 1e308 MPa",
    );
    refused(
        case(
            r#"{ "name": "PLA", "E": 1200, "nu": 0.5 }"#,
            &load("[0, 0, -1]"),
        ),
        "Poisson",
    );
    refused(
        case(
            pla,
            r#"{ "name": "ball", "region": { "sphere": { "center": [0, 0, 0], "radius": -5 } }, "force_N": [1, 0, 0] }"#,
        ),
        "radius is -5 mm",
    );
    refused(
        case(
            pla,
            r#"{ "name": "cut", "region": { "halfspace": { "point": [0, 0, 0], "normal": [0, 0, 0] } }, "force_N": [1, 0, 0] }"#,
        ),
        "normal is zero",
    );
    refused(
        case(
            pla,
            r#"{ "name": "box", "region": { "box": { "min": [1, 0, 0], "max": [0, 1, 1] } }, "force_N": [1, 0, 0] }"#,
        ),
        "lies above its max",
    );
    // Gravity alone loads the part; a µN load does too; supports alone are read (the viewer
    // adds picked loads), not used.
    let weight = format!(r#"{{ "supports": [{held}], "gravity_m_s2": [0, 0, -9.81] }}"#);
    assert!(LoadCase::from_json(&weight, "t").unwrap().check().is_ok());
    let tiny = LoadCase::from_json(&case(pla, &load("[0, 0, -1e-6]")), "t").unwrap();
    assert!(tiny.check().is_ok());
    assert!(LoadCase::from_json(&case(pla, ""), "t").is_ok());
    // Built in code, the same check when applied.
    let mut lc = LoadCase::from_json(&case(pla, &load("[0, 0, -1]")), "t").unwrap();
    lc.loads[0].force_n = Some([0.0; 3]);
    let mut m = VoxelModel::solid([2, 2, 2], 1.0, Material::new("x", 1.0, 0.1));
    assert_eq!(lc.apply(&mut m), Err(LoadCaseError::Unloaded { loads: 1 }));
}
