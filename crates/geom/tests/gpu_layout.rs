//! The Rust parameter blocks of geom's kernels match their WGSL structs (naga's reflection):
//! the same members, types, offsets and size, so the layouts cannot drift apart.

use geom::assert_wgsl_layout;
use geom::field::SchwarzPParams;
use geom::gpu::layout::layout_of;

#[test]
fn schwarz_p_params_match_the_wgsl() {
    assert_wgsl_layout!(
        geom::gpu::SCHWARZ_P,
        "Params",
        SchwarzPParams {
            inv_period,
            level,
            nx,
            ny,
            nz,
            count,
            _pad0,
            _pad1
        }
    );
    // Both kernels of the file take it.
    for entry in ["fn grid(", "fn points("] {
        assert!(geom::gpu::SCHWARZ_P.contains(entry));
    }
}

#[test]
fn geom_lists_only_its_own_shaders() {
    let names: Vec<&str> = geom::gpu::SHADERS.iter().map(|(n, _)| *n).collect();
    assert_eq!(names, ["schwarz_p.wgsl"]);
}

const DRIFTED: &str = "
struct P { a: f32, b: vec3<f32>, c: u32 };
@group(0) @binding(0) var<uniform> p: P;
@compute @workgroup_size(1) fn main() { _ = p.a; }
";

#[repr(C)]
#[derive(Clone, Copy)]
struct Packed {
    a: f32,
    b: [f32; 3],
    c: u32,
}

#[repr(C)]
#[derive(Clone, Copy)]
struct Aligned {
    a: f32,
    _gap: [u32; 3],
    b: [f32; 3],
    c: u32,
}

#[repr(C)]
#[derive(Clone, Copy)]
struct Retyped {
    a: u32,
    b: [f32; 3],
    c: u32,
}

#[test]
fn the_check_catches_offsets_types_and_names() {
    // naga: vec3<f32> aligns to 16, so b sits at 16 and c right after it, at 28.
    let l = layout_of(DRIFTED, "P").unwrap();
    assert_eq!(
        l.offsets(),
        [
            ("a".to_string(), 0),
            ("b".to_string(), 16),
            ("c".to_string(), 28)
        ]
    );
    assert_eq!(l.span, 32);
    assert_eq!(l.members[1].ty, "vec3<f32>");
    let fails = |f: fn()| std::panic::catch_unwind(f).is_err();
    // A packed Rust struct puts b at 4: caught.
    assert!(fails(|| assert_wgsl_layout!(
        DRIFTED,
        "P",
        Packed { a, b, c }
    )));
    // u32 where the WGSL has f32: caught.
    assert!(fails(|| assert_wgsl_layout!(
        DRIFTED,
        "P",
        Retyped { a, b, c }
    )));
    // An extra Rust member (the padding, named): caught by name.
    assert!(fails(|| assert_wgsl_layout!(
        DRIFTED,
        "P",
        Aligned { a, _gap, b, c }
    )));
    // A missing type: an error, not a pass.
    assert!(layout_of(DRIFTED, "Q").is_err());
    let _ = (
        Packed {
            a: 0.0,
            b: [0.0; 3],
            c: 0,
        },
        Retyped {
            a: 0,
            b: [0.0; 3],
            c: 0,
        },
    );
    let _ = Aligned {
        a: 0.0,
        _gap: [0; 3],
        b: [0.0; 3],
        c: 0,
    };
}
