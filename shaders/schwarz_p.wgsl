// Schwarz P implicit field, f(p) = cos(2πx/P) + cos(2πy/P) + cos(2πz/P) − level.
// The CPU twin is `geom::field::SchwarzP::eval`: the same f32 operations in the same order.
// The phase is reduced exactly (one correctly rounded multiply, then fract) before `cos`,
// so the result does not depend on the driver's `cos` range reduction.

struct Params {
    inv_period: f32,
    level: f32,
    nx: u32,
    ny: u32,
    nz: u32,
    count: u32,
    _pad0: u32,
    _pad1: u32,
};

@group(0) @binding(0) var<uniform> params: Params;
// Grid mode: x, y, z sample coordinates (nx + ny + nz values). Point mode: xyz triples.
@group(0) @binding(1) var<storage, read> coords: array<f32>;
@group(0) @binding(2) var<storage, read_write> out: array<f32>;

const TAU: f32 = 6.2831855;

fn wave(x: f32) -> f32 {
    let t = x * params.inv_period;
    return cos(TAU * (t - floor(t)));
}

fn schwarz_p(x: f32, y: f32, z: f32) -> f32 {
    return wave(x) + wave(y) + wave(z) - params.level;
}

@compute @workgroup_size(8, 8, 1)
fn grid(@builtin(global_invocation_id) id: vec3<u32>) {
    if (id.x >= params.nx || id.y >= params.ny || id.z >= params.nz) {
        return;
    }
    let x = coords[id.x];
    let y = coords[params.nx + id.y];
    let z = coords[params.nx + params.ny + id.z];
    out[(id.z * params.ny + id.y) * params.nx + id.x] = schwarz_p(x, y, z);
}

@compute @workgroup_size(64, 1, 1)
fn points(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) nw: vec3<u32>) {
    let i = id.x + id.y * nw.x * 64u;
    if (i >= params.count) {
        return;
    }
    out[i] = schwarz_p(coords[3u * i], coords[3u * i + 1u], coords[3u * i + 2u]);
}
