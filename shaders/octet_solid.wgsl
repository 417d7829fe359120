// The printed solid of an octet infill: the lattice walls (each cell minus its cavity, the
// cell scaled by σ about its centre) united with the shell within T of the part's surface,
// negative inside. The CPU twin is `octet::solid::OctetSolid::eval`: the same f32 operations
// in the same order (see its module documentation for the tables).

struct Params {
    origin: vec3<f32>,
    inv_norm: f32,
    inv_b: vec3<f32>,
    shell: f32,
    table_lo: vec3<i32>,
    far: f32,
    table_dims: vec3<u32>,
    count: u32,
    sdf_lo: vec3<f32>,
    sdf_h: f32,
    sdf_dims: vec3<u32>,
    pad: u32,
};

@group(0) @binding(0) var<uniform> params: Params;
// xyz triples.
@group(0) @binding(1) var<storage, read> pts: array<f32>;
// 9 slots per unit box: the leaf of each corner octahedron's piece, then the tetrahedron's.
@group(0) @binding(2) var<storage, read> slots: array<u32>;
// Per leaf: centre.xyz (q), k = σ·R·s, shape code, 0, 0, 0.
@group(0) @binding(3) var<storage, read> cells: array<f32>;
// The part's signed distance on a grid (x fastest).
@group(0) @binding(4) var<storage, read> sdf: array<f32>;
@group(0) @binding(5) var<storage, read_write> out: array<f32>;

fn lattice(p: vec3<f32>) -> f32 {
    let q = vec3<f32>((p.x - params.origin.x) * params.inv_b.x, (p.y - params.origin.y) * params.inv_b.y, (p.z - params.origin.z) * params.inv_b.z);
    let fl = floor(q);
    let b = vec3<i32>(i32(fl.x), i32(fl.y), i32(fl.z));
    let r = b - params.table_lo;
    if (r.x < 0 || r.y < 0 || r.z < 0 || r.x >= i32(params.table_dims.x) || r.y >= i32(params.table_dims.y) || r.z >= i32(params.table_dims.z)) {
        return params.far;
    }
    let f = q - fl;
    let odd = ((b.x + b.y + b.z) & 1) == 1;
    var slot = 8u;
    for (var c = 0u; c < 8u; c = c + 1u) {
        let d = vec3<f32>(f32(c & 1u), f32((c >> 1u) & 1u), f32((c >> 2u) & 1u));
        let odd_corner = ((((c & 1u) + ((c >> 1u) & 1u) + ((c >> 2u) & 1u)) & 1u) == 1u) != odd;
        if (!odd_corner) {
            continue;
        }
        let l1 = abs(f.x - d.x) + abs(f.y - d.y) + abs(f.z - d.z);
        if (l1 < 1.0) {
            slot = c;
            break;
        }
    }
    let idx = (u32(r.z) * params.table_dims.y + u32(r.y)) * params.table_dims.x + u32(r.x);
    let leaf = slots[9u * idx + slot];
    if (leaf == 0xffffffffu) {
        return params.far;
    }
    let j = 8u * leaf;
    let u = vec3<f32>(q.x - cells[j], q.y - cells[j + 1u], q.z - cells[j + 2u]);
    let shape = cells[j + 4u];
    var g = 0.0;
    if (shape == 0.0) {
        g = abs(u.x) + abs(u.y) + abs(u.z);
    } else if (shape == 1.0) {
        g = max(max(max(u.x + u.y + u.z, -u.x - u.y + u.z), -u.x + u.y - u.z), u.x - u.y - u.z);
    } else {
        g = max(max(max(-u.x - u.y - u.z, u.x + u.y - u.z), u.x - u.y + u.z), -u.x + u.y + u.z);
    }
    return (cells[j + 3u] - g) * params.inv_norm;
}

fn axis(x: f32, n: u32) -> vec2<f32> {
    // .x the lower sample (as f32), .y the weight of the upper one.
    let c = clamp(x, 0.0, f32(n - 1u));
    let i = min(floor(c), f32(n - 2u));
    return vec2<f32>(i, c - i);
}

fn shell(p: vec3<f32>) -> f32 {
    let ax = axis((p.x - params.sdf_lo.x) / params.sdf_h, params.sdf_dims.x);
    let ay = axis((p.y - params.sdf_lo.y) / params.sdf_h, params.sdf_dims.y);
    let az = axis((p.z - params.sdf_lo.z) / params.sdf_h, params.sdf_dims.z);
    let nx = params.sdf_dims.x;
    let ny = params.sdf_dims.y;
    let i = u32(ax.x);
    let j = u32(ay.x);
    let k = u32(az.x);
    let b00 = (k * ny + j) * nx + i;
    let b10 = (k * ny + j + 1u) * nx + i;
    let b01 = ((k + 1u) * ny + j) * nx + i;
    let b11 = ((k + 1u) * ny + j + 1u) * nx + i;
    let x00 = sdf[b00] + (sdf[b00 + 1u] - sdf[b00]) * ax.y;
    let x10 = sdf[b10] + (sdf[b10 + 1u] - sdf[b10]) * ax.y;
    let x01 = sdf[b01] + (sdf[b01 + 1u] - sdf[b01]) * ax.y;
    let x11 = sdf[b11] + (sdf[b11 + 1u] - sdf[b11]) * ax.y;
    let y0 = x00 + (x10 - x00) * ay.y;
    let y1 = x01 + (x11 - x01) * ay.y;
    let d = y0 + (y1 - y0) * az.y;
    return -d - params.shell;
}

@compute @workgroup_size(64, 1, 1)
fn points(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) n: vec3<u32>) {
    let i = id.x + id.y * n.x * 64u;
    if (i >= params.count) {
        return;
    }
    let p = vec3<f32>(pts[3u * i], pts[3u * i + 1u], pts[3u * i + 2u]);
    out[i] = min(lattice(p), shell(p));
}
