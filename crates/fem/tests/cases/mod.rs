//! Analytic cases shared by the judge's tests and the `locking` example.

use fem::loadcase::LoadCase;

/// Timoshenko's tip deflection of a cantilever of length `l` and square section `b` × `b`
/// (mm) under a tip force `f` (N): P L³ / 3EI + P L / κGA, κ = 10(1 + ν)/(12 + 11ν).
pub fn timoshenko_tip(l: f64, b: f64, e: f64, nu: f64, f: f64) -> f64 {
    let (i, a, g) = (b.powi(4) / 12.0, b * b, e / (2.0 * (1.0 + nu)));
    let kappa = 10.0 * (1.0 + nu) / (12.0 + 11.0 * nu);
    f * l.powi(3) / (3.0 * e * i) + f * l / (kappa * g * a)
}

/// Whether `p` lies in the box [0, size] (open at its far faces, so a voxel centre on one
/// is out).
pub fn in_box(p: [f64; 3], size: [f64; 3]) -> bool {
    (0..3).all(|a| p[a] > 0.0 && p[a] < size[a])
}

/// The beam [0, l] × [0, b]²: every node of x = 0 held, `f` N in −z over the end face (the
/// faces facing +x in the last 3 mm, wherever the voxels put the end).
pub fn cantilever_case(l: f64, b: f64, f: f64) -> LoadCase {
    let json = format!(
        r#"{{
  "supports": [{{ "name": "wall", "region": {{ "halfspace": {{ "point": [0.001, 0, 0], "normal": [-1, 0, 0] }} }}, "fix": ["x", "y", "z"] }}],
  "loads": [{{ "name": "tip", "region": {{ "box": {{ "min": [{}, -1, -1], "max": [{}, {}, {}] }} }},
    "facing": {{ "direction": [1, 0, 0], "angle_deg": 1 }}, "force_N": [0, 0, {}] }}]
}}"#,
        l - 3.0,
        l + 1.0,
        b + 1.0,
        b + 1.0,
        -f
    );
    LoadCase::from_json(&json, "cantilever").expect("a valid case")
}
