//! How many elements across a wall each hexahedron needs: a 40 × 4 × 4 mm cantilever (or
//! L × 4 × 4 with L the first argument)
//! (clamped at x = 0, 10 N down over its end face) against Timoshenko's tip deflection, at
//! 1–8 elements across, trilinear and incompatible-mode. `cargo run --release -p fem
//! --example locking`.

use fem::judge::{JudgeOptions, Loading, Solid, judge};
use fem::{Element, Material};

fn main() {
    // The length as the first argument (default 40 mm).
    let l: f64 = std::env::args()
        .nth(1)
        .map_or(40.0, |a| a.parse().expect("a length in mm"));
    let (b, e, nu, f) = (4.0, 2000.0, 0.3, 10.0);
    let want = fem_cases::timoshenko_tip(l, b, e, nu, f);
    println!("Timoshenko tip deflection: {want:.5} mm");
    println!("across  h(mm)  trilinear(err)  incompatible(err)");
    let case = fem_cases::cantilever_case(l, b, f);
    let inside = |p: [f64; 3]| fem_cases::in_box(p, [l, b, b]) as u8;
    let solid = Solid {
        bounds: ([0.0; 3], [l, b, b]),
        material_at: &inside,
        materials: vec![Material::new("test", e, nu)],
        voxels: None,
    };
    for n in [1, 2, 3, 4, 6, 8] {
        let h = b / n as f64;
        let mut row = format!("{n:>6}  {h:.3}");
        for element in [Element::Trilinear, Element::Incompatible] {
            let v = judge(
                &solid,
                &Loading::Case(&case),
                &JudgeOptions {
                    h_mm: Some(h),
                    wall_mm: Some(b),
                    element,
                    ..Default::default()
                },
            )
            .expect("judged");
            let u = v.fine.max_displacement_mm[0];
            row += &format!("  {u:.4} ({:+.2} %)", 100.0 * (u / want - 1.0));
        }
        println!("{row}");
    }
}

/// The cantilever shared with `tests/judge.rs`.
#[path = "../tests/cases/mod.rs"]
mod fem_cases;
