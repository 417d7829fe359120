//! The GPU runtime for repeated work: kernels cached on the device, several input bindings,
//! buffers kept and grown between calls, and why no adapter was found.
//!
//! The GPU tests skip without an adapter unless REQUIRE_GPU=1.

use geom::gpu::{Gpu, GpuError, dispatch_1d};
use std::sync::Arc;

fn require_gpu() -> Option<&'static Gpu> {
    match Gpu::get() {
        Ok(g) => Some(g),
        Err(e) if std::env::var_os("REQUIRE_GPU").is_some_and(|v| v != "0") => {
            panic!("REQUIRE_GPU is set: {e}")
        }
        Err(e) => {
            eprintln!(
                "note: {e}; GPU runtime not checked (set REQUIRE_GPU=1 to make this a failure)"
            );
            None
        }
    }
}

/// out[i] = a[i] · scale + b[i] for i < n; the rest of the output is left alone.
const TWO_INPUTS: &str = "
struct Params { scale: f32, n: u32, _pad0: u32, _pad1: u32 };
@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> a: array<f32>;
@group(0) @binding(2) var<storage, read> b: array<u32>;
@group(0) @binding(3) var<storage, read_write> out: array<f32>;
@compute @workgroup_size(64, 1, 1)
fn main(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) nw: vec3<u32>) {
    let i = id.x + id.y * nw.x * 64u;
    if (i >= params.n) {
        return;
    }
    out[i] = a[i] * params.scale + f32(b[i]);
}
";

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    scale: f32,
    n: u32,
    _pad0: u32,
    _pad1: u32,
}

#[test]
fn params_match_the_test_kernel() {
    geom::assert_wgsl_layout!(
        TWO_INPUTS,
        "Params",
        Params {
            scale,
            n,
            _pad0,
            _pad1
        }
    );
}

fn run(g: &Gpu, k: &geom::gpu::Kernel, n: usize, out_len: usize, scale: f32) -> Vec<f32> {
    let a: Vec<f32> = (0..n).map(|i| i as f32 * 0.5).collect();
    let b: Vec<u32> = (0..n).map(|i| (i % 7) as u32).collect();
    let p = Params {
        scale,
        n: n as u32,
        _pad0: 0,
        _pad1: 0,
    };
    let out = k
        .run_with(
            g,
            &p,
            &[bytemuck::cast_slice(&a), bytemuck::cast_slice(&b)],
            out_len,
            dispatch_1d(n, 64),
        )
        .unwrap();
    assert_eq!(out.len(), out_len);
    for (i, &v) in out.iter().enumerate() {
        let want = if i < n {
            a[i] * scale + b[i] as f32
        } else {
            0.0
        };
        assert_eq!(v, want, "n={n}, out_len={out_len}: element {i}");
    }
    out
}

#[test]
fn kernels_are_cached_on_the_device() {
    let Some(g) = require_gpu() else { return };
    let k1 = g.kernel_with_inputs("test.two_inputs.cache", TWO_INPUTS, "main", 2);
    let k2 = g.kernel_with_inputs("test.two_inputs.cache", TWO_INPUTS, "main", 2);
    assert!(Arc::ptr_eq(&k1, &k2));
    assert_eq!(k1.inputs(), 2);
    // geom's own kernels too: the same one on every call.
    let f = geom::field::SchwarzP {
        period: 2.0,
        level: 0.0,
    };
    let _ = f.eval_points_gpu(g, &[geom::glam::Vec3::ZERO]).unwrap();
    let a = g.kernel("geom.schwarz_p.points", geom::gpu::SCHWARZ_P, "points");
    let _ = f.eval_points_gpu(g, &[geom::glam::Vec3::ONE]).unwrap();
    let b = g.kernel("geom.schwarz_p.points", geom::gpu::SCHWARZ_P, "points");
    assert!(Arc::ptr_eq(&a, &b));
}

#[test]
fn two_inputs_and_buffers_grown_only_when_needed() {
    let Some(g) = require_gpu() else { return };
    let k = g.kernel_with_inputs("test.two_inputs.growth", TWO_INPUTS, "main", 2);
    // [params, a, b, output, readback], bytes.
    let mut sizes = Vec::new();
    for (n, out_len) in [
        (100, 100),
        (1000, 1000),
        (500, 500),
        (1000, 1000),
        (10, 1000),
        (2000, 2000),
        (2100, 2100),
    ] {
        run(g, &k, n, out_len, 1.5);
        sizes.push(k.buffer_sizes());
    }
    let col = |c: usize| sizes.iter().map(|s| s[c]).collect::<Vec<u64>>();
    assert!(col(0).iter().all(|&s| s == 16), "params: {:?}", col(0));
    // a: grown to what the call needs (4000 bytes), kept for smaller calls, then grown to
    // at least twice the old size when a call needs more (8000, then 8400 → 16000).
    assert_eq!(col(1), [400, 4000, 4000, 4000, 4000, 8000, 16000]);
    assert_eq!(col(2), col(1));
    assert_eq!(col(3), [400, 4000, 4000, 4000, 4000, 8000, 16000]);
    assert_eq!(col(4), col(3));
    // The output a call does not write reads back as 0 even after a larger call (checked in
    // `run`: the (10, 1000) call above). Released buffers come back at the size needed.
    k.release_buffers();
    assert_eq!(k.buffer_sizes(), [0; 5]);
    run(g, &k, 30, 30, 0.5);
    assert_eq!(k.buffer_sizes(), [16, 120, 120, 120, 120]);
}

#[test]
fn the_simple_call_still_works_and_a_wrong_input_count_is_refused() {
    let Some(g) = require_gpu() else { return };
    let k = g.kernel_with_inputs("test.two_inputs.refuse", TWO_INPUTS, "main", 2);
    let e = k.run(g, &[0u8; 16], &[0u8; 16], 4, [1, 1, 1]).unwrap_err();
    assert!(matches!(e, GpuError::Call(_)), "{e}");
    assert!(
        e.to_string().contains("takes 2 input buffer(s), got 1"),
        "{e}"
    );
    // The kernel is fine afterwards.
    run(g, &k, 70, 70, -2.0);
    // The one-input call of geom's points kernel, with raw bytes.
    let k1 = g.kernel("geom.schwarz_p.points", geom::gpu::SCHWARZ_P, "points");
    let p = geom::field::SchwarzPParams {
        inv_period: 0.5,
        level: 0.25,
        count: 2,
        ..Default::default()
    };
    let pts = [0.0f32, 0.0, 0.0, 1.0, 1.0, 1.0];
    let out = k1
        .run(
            g,
            bytemuck::bytes_of(&p),
            bytemuck::cast_slice(&pts),
            2,
            [1, 1, 1],
        )
        .unwrap();
    assert_eq!(out, [3.0 - 0.25, -3.0 - 0.25]);
}

/// Runs this test binary's `diagnostics_child` with `env` and gives its stdout and stderr.
fn child(env: &[(&str, &str)]) -> (String, String) {
    let mut cmd = std::process::Command::new(std::env::current_exe().unwrap());
    cmd.args([
        "--exact",
        "diagnostics_child",
        "--nocapture",
        "--test-threads=1",
    ])
    .env("GPU_DIAG_CHILD", "1");
    for (k, v) in env {
        cmd.env(k, v);
    }
    let o = cmd.output().unwrap();
    assert!(
        o.status.success(),
        "child failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    (
        String::from_utf8_lossy(&o.stdout).into(),
        String::from_utf8_lossy(&o.stderr).into(),
    )
}

#[test]
fn diagnostics_child() {
    if std::env::var_os("GPU_DIAG_CHILD").is_none() {
        return;
    }
    match Gpu::get() {
        Ok(g) => println!("ADAPTER {}", g.info.name),
        Err(e) => println!("ERROR {e}"),
    }
    // Warns once however often it is asked.
    for _ in 0..3 {
        let _ = Gpu::get_or_warn();
    }
}

#[test]
fn no_adapter_says_why_per_backend() {
    // No Vulkan driver: the loader is pointed at a manifest that does not exist.
    let none = "/nonexistent/trabecula_no_icd.json";
    let (out, err) = child(&[
        ("VK_DRIVER_FILES", none),
        ("VK_ICD_FILENAMES", none),
        ("WGPU_ADAPTER_NAME", ""),
    ]);
    let line = out
        .lines()
        .find_map(|l| l.split_once("ERROR ").map(|(_, e)| e))
        .unwrap_or_else(|| panic!("{out}"));
    assert!(line.contains("Vulkan: "), "{line}");
    assert!(
        line.contains("no Vulkan ICD") || line.contains("no Vulkan loader"),
        "{line}"
    );
    assert!(line.contains("adapter request failed"), "{line}");
    assert!(
        line.contains(none) || line.contains("no Vulkan loader"),
        "{line}"
    );
    assert_eq!(
        err.matches("computing on the CPU instead").count(),
        1,
        "{err}"
    );
    // A backend not compiled in, asked for by name.
    let (out, _) = child(&[("WGPU_BACKEND", "gl")]);
    assert!(
        out.contains("ERROR ") && out.contains("Gl: support not compiled in"),
        "{out}"
    );
}

#[test]
fn adapter_chosen_by_name() {
    let Some(g) = require_gpu() else { return };
    let name = g.info.name.clone();
    let prefix: String = name.chars().take(4).collect();
    let (out, err) = child(&[("WGPU_ADAPTER_NAME", &prefix)]);
    assert!(out.contains(&format!("ADAPTER {name}")), "{out}");
    assert!(!err.contains("computing on the CPU"), "{err}");
    let (out, _) = child(&[("WGPU_ADAPTER_NAME", "no such adapter, surely")]);
    assert!(
        out.contains("matches none of the adapters found") && out.contains(&name),
        "{out}"
    );
}
