// The graded TPMS field of the tpms crate (eq. 1 and 5 of the TPMS-injection paper):
// F(x) = cos(2πx f) + cos(2πy f) + γ cos(2πz f) for Schwarz P, with the frequency f = 1/P(x),
// γ(x) and the channel's half width sampled on a design grid (trilinear, clamped), gyroid and
// diamond with the same machinery (γ scales the z wave). Forms: 0 the solid {F > t} (t − F),
// 1 the sheet {|F| < t} (|F| − t), 2 the channel (the injected volume: |F|/|∇F| < w/2, deeper
// than the shell), 3 the print (the shell within T of the part's surface and the walls
// T_wall thick around the channel). Negative inside. Bores (the entry hole and the vents,
// capsules) are injected volume in the channel form and carved from the print, which prints a
// sleeve T_wall thick around them wherever they are not channel. The CPU twin is
// `tpms::field::TpmsField::eval`: the same f32 operations in the same order.

struct Params {
    design_lo: vec3<f32>,
    design_h: f32,
    design_dims: vec3<u32>,
    surface: u32,
    sdf_lo: vec3<f32>,
    sdf_h: f32,
    sdf_dims: vec3<u32>,
    form: u32,
    level: f32,
    shell: f32,
    wall: f32,
    count: u32,
    holes: u32,
};

@group(0) @binding(0) var<uniform> params: Params;
// xyz triples.
@group(0) @binding(1) var<storage, read> pts: array<f32>;
// Per design node: frequency 1/P (mm⁻¹), γ, half width w/2 (mm), 0.
@group(0) @binding(2) var<storage, read> design: array<f32>;
// The part's signed distance (negative inside) on its grid, x fastest.
@group(0) @binding(3) var<storage, read> sdf: array<f32>;
// Per bore: one end (xyz), its radius, the other end (xyz), 0.
@group(0) @binding(4) var<storage, read> holes: array<f32>;
@group(0) @binding(5) var<storage, read_write> out: array<f32>;

const TAU: f32 = 6.2831855;

fn axis(x: f32, lo: f32, h: f32, n: u32) -> vec2<f32> {
    // .x the lower sample (as f32), .y the weight of the upper one.
    let c = clamp((x - lo) / h, 0.0, f32(n - 1u));
    let i = min(floor(c), f32(n - 2u));
    return vec2<f32>(i, c - i);
}

fn design_at(p: vec3<f32>, ch: u32) -> f32 {
    let n = params.design_dims;
    let ax = axis(p.x, params.design_lo.x, params.design_h, n.x);
    let ay = axis(p.y, params.design_lo.y, params.design_h, n.y);
    let az = axis(p.z, params.design_lo.z, params.design_h, n.z);
    let i = u32(ax.x);
    let j = u32(ay.x);
    let k = u32(az.x);
    let b00 = ((k * n.y + j) * n.x + i) * 4u + ch;
    let b10 = ((k * n.y + j + 1u) * n.x + i) * 4u + ch;
    let b01 = (((k + 1u) * n.y + j) * n.x + i) * 4u + ch;
    let b11 = (((k + 1u) * n.y + j + 1u) * n.x + i) * 4u + ch;
    let x00 = design[b00] + (design[b00 + 4u] - design[b00]) * ax.y;
    let x10 = design[b10] + (design[b10 + 4u] - design[b10]) * ax.y;
    let x01 = design[b01] + (design[b01 + 4u] - design[b01]) * ax.y;
    let x11 = design[b11] + (design[b11 + 4u] - design[b11]) * ax.y;
    let y0 = x00 + (x10 - x00) * ay.y;
    let y1 = x01 + (x11 - x01) * ay.y;
    return y0 + (y1 - y0) * az.y;
}

fn sdf_at(p: vec3<f32>) -> f32 {
    let n = params.sdf_dims;
    let ax = axis(p.x, params.sdf_lo.x, params.sdf_h, n.x);
    let ay = axis(p.y, params.sdf_lo.y, params.sdf_h, n.y);
    let az = axis(p.z, params.sdf_lo.z, params.sdf_h, n.z);
    let i = u32(ax.x);
    let j = u32(ay.x);
    let k = u32(az.x);
    let b00 = (k * n.y + j) * n.x + i;
    let b10 = (k * n.y + j + 1u) * n.x + i;
    let b01 = ((k + 1u) * n.y + j) * n.x + i;
    let b11 = ((k + 1u) * n.y + j + 1u) * n.x + i;
    let x00 = sdf[b00] + (sdf[b00 + 1u] - sdf[b00]) * ax.y;
    let x10 = sdf[b10] + (sdf[b10 + 1u] - sdf[b10]) * ax.y;
    let x01 = sdf[b01] + (sdf[b01 + 1u] - sdf[b01]) * ax.y;
    let x11 = sdf[b11] + (sdf[b11 + 1u] - sdf[b11]) * ax.y;
    let y0 = x00 + (x10 - x00) * ay.y;
    let y1 = x01 + (x11 - x01) * ay.y;
    return y0 + (y1 - y0) * az.y;
}

// The phase 2π·fract(x f), reduced exactly before cos and sin.
fn phase(x: f32, f: f32) -> f32 {
    let t = x * f;
    return TAU * (t - floor(t));
}

// .x F, .y |∇F| / (2π f) (the gradient at a locally constant frequency).
fn tpms(p: vec3<f32>, f: f32, g: f32) -> vec2<f32> {
    let a = phase(p.x, f);
    let b = phase(p.y, f);
    let c = phase(p.z, f);
    let ca = cos(a);
    let sa = sin(a);
    let cb = cos(b);
    let sb = sin(b);
    let cc = g * cos(c);
    let sc = g * sin(c);
    var v = 0.0;
    var dx = 0.0;
    var dy = 0.0;
    var dz = 0.0;
    if (params.surface == 0u) {
        v = ca + cb + cc;
        dx = -sa;
        dy = -sb;
        dz = -sc;
    } else if (params.surface == 1u) {
        v = sa * cb + sb * cc + sc * ca;
        dx = ca * cb - sc * sa;
        dy = cb * cc - sa * sb;
        dz = ca * cc - sb * sc;
    } else {
        v = sa * sb * sc + sa * cb * cc + ca * sb * cc + ca * cb * sc;
        dx = ca * sb * sc + ca * cb * cc - sa * sb * cc - sa * cb * sc;
        dy = sa * cb * sc - sa * sb * cc + ca * cb * cc - ca * sb * sc;
        dz = sa * sb * cc - sa * cb * sc - ca * sb * sc + ca * cb * cc;
    }
    return vec2<f32>(v, sqrt(dx * dx + dy * dy + dz * dz));
}

// The distance to the nearest bore, negative inside one; 1e30 when there is none.
fn bores(p: vec3<f32>) -> f32 {
    var best = 1e30;
    for (var h = 0u; h < params.holes; h = h + 1u) {
        let o = 8u * h;
        let dx = p.x - holes[o];
        let dy = p.y - holes[o + 1u];
        let dz = p.z - holes[o + 2u];
        let ex = holes[o + 4u] - holes[o];
        let ey = holes[o + 5u] - holes[o + 1u];
        let ez = holes[o + 6u] - holes[o + 2u];
        let ee = max(ex * ex + ey * ey + ez * ez, 1e-12);
        let t = min(max((dx * ex + dy * ey + dz * ez) / ee, 0.0), 1.0);
        let qx = dx - t * ex;
        let qy = dy - t * ey;
        let qz = dz - t * ez;
        best = min(best, sqrt(qx * qx + qy * qy + qz * qz) - holes[o + 3u]);
    }
    return best;
}

fn value(p: vec3<f32>) -> f32 {
    let f = design_at(p, 0u);
    let g = design_at(p, 1u);
    let r = tpms(p, f, g);
    if (params.form == 0u) {
        return params.level - r.x;
    }
    if (params.form == 1u) {
        return abs(r.x) - params.level;
    }
    // The first-order distance to the zero set, mm.
    let dist = abs(r.x) / max(TAU * f * r.y, 1e-6);
    let half = design_at(p, 2u);
    let d = sdf_at(p);
    let channel = max(dist - half, d + params.shell);
    let bore = bores(p);
    if (params.form == 2u) {
        return min(channel, max(bore, d));
    }
    let walls = max(dist - half - params.wall, half - dist);
    let print = min(walls, -d - params.shell);
    let sleeve = max(max(bore - params.wall, -bore), half - dist);
    return min(max(print, -bore), sleeve);
}

@compute @workgroup_size(64, 1, 1)
fn points(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) nw: vec3<u32>) {
    let i = id.x + id.y * nw.x * 64u;
    if (i >= params.count) {
        return;
    }
    out[i] = value(vec3<f32>(pts[3u * i], pts[3u * i + 1u], pts[3u * i + 2u]));
}
