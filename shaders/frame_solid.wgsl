// The printed solid of a global-stiffness frame: the shell within ζ of the part's surface
// united with capsules around the interior beams, negative inside. The CPU twin is
// `frame::solid::FrameSolid::eval`: the same f32 operations in the same order (see its module
// documentation for the grid and the lists).

struct Params {
    lo: vec3<f32>,
    cell: f32,
    dims: vec3<u32>,
    far: f32,
    count: u32,
    tri_start: u32,
    strut_items: u32,
    tri_items: u32,
};

@group(0) @binding(0) var<uniform> params: Params;
// xyz triples.
@group(0) @binding(1) var<storage, read> pts: array<f32>;
// Strut cell starts, triangle cell starts, strut items, triangle items.
@group(0) @binding(2) var<storage, read> lists: array<u32>;
// Per strut: a.xyz, r, b.xyz, 0.
@group(0) @binding(3) var<storage, read> struts: array<f32>;
// Per triangle: a.xyz, ζ_a, b.xyz, ζ_b, c.xyz, ζ_c, n.xyz, n·a (its unit normal).
@group(0) @binding(4) var<storage, read> tris: array<f32>;
@group(0) @binding(5) var<storage, read_write> out: array<f32>;

fn dot3(a: vec3<f32>, b: vec3<f32>) -> f32 {
    return a.x * b.x + a.y * b.y + a.z * b.z;
}

fn clamp01(x: f32) -> f32 {
    if (x < 0.0) {
        return 0.0;
    }
    if (x > 1.0) {
        return 1.0;
    }
    return x;
}

fn segment_distance(p: vec3<f32>, a: vec3<f32>, b: vec3<f32>) -> f32 {
    let d = b - a;
    let ap = p - a;
    let dd = dot3(d, d);
    var t = 0.0;
    if (dd > 0.0) {
        t = clamp01(dot3(ap, d) / dd);
    }
    let q = vec3<f32>(ap.x - d.x * t, ap.y - d.y * t, ap.z - d.z * t);
    return sqrt(dot3(q, q));
}

// Squared distance and the closest point's barycentric weights (Ericson §5.1.5), in .x and
// .yzw.
fn triangle_closest(p: vec3<f32>, a: vec3<f32>, b: vec3<f32>, c: vec3<f32>) -> vec4<f32> {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = dot3(ab, ap);
    let d2 = dot3(ac, ap);
    var w = vec3<f32>(0.0, 0.0, 0.0);
    if (d1 <= 0.0 && d2 <= 0.0) {
        w = vec3<f32>(1.0, 0.0, 0.0);
    } else {
        let bp = p - b;
        let d3 = dot3(ab, bp);
        let d4 = dot3(ac, bp);
        if (d3 >= 0.0 && d4 <= d3) {
            w = vec3<f32>(0.0, 1.0, 0.0);
        } else {
            let vc = d1 * d4 - d3 * d2;
            if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0) {
                let v = d1 / (d1 - d3);
                w = vec3<f32>(1.0 - v, v, 0.0);
            } else {
                let cp = p - c;
                let d5 = dot3(ab, cp);
                let d6 = dot3(ac, cp);
                if (d6 >= 0.0 && d5 <= d6) {
                    w = vec3<f32>(0.0, 0.0, 1.0);
                } else {
                    let vb = d5 * d2 - d1 * d6;
                    if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0) {
                        let ww = d2 / (d2 - d6);
                        w = vec3<f32>(1.0 - ww, 0.0, ww);
                    } else {
                        let va = d3 * d6 - d5 * d4;
                        if (va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0) {
                            let ww = (d4 - d3) / ((d4 - d3) + (d5 - d6));
                            w = vec3<f32>(0.0, 1.0 - ww, ww);
                        } else {
                            let den = 1.0 / (va + vb + vc);
                            let v = vb * den;
                            let ww = vc * den;
                            w = vec3<f32>(1.0 - v - ww, v, ww);
                        }
                    }
                }
            }
        }
    }
    let q = vec3<f32>(
        a.x * w.x + b.x * w.y + c.x * w.z - p.x,
        a.y * w.x + b.y * w.y + c.y * w.z - p.y,
        a.z * w.x + b.z * w.y + c.z * w.z - p.z,
    );
    return vec4<f32>(dot3(q, q), w);
}

fn solid(p: vec3<f32>) -> f32 {
    let q = floor((p - params.lo) / params.cell);
    if (q.x < 0.0 || q.y < 0.0 || q.z < 0.0 || q.x >= f32(params.dims.x) || q.y >= f32(params.dims.y) || q.z >= f32(params.dims.z)) {
        return params.far;
    }
    let k = (u32(q.z) * params.dims.y + u32(q.y)) * params.dims.x + u32(q.x);
    var best = params.far;
    for (var i = lists[k]; i < lists[k + 1u]; i = i + 1u) {
        let j = lists[params.strut_items + i] * 8u;
        let d = segment_distance(p, vec3<f32>(struts[j], struts[j + 1u], struts[j + 2u]), vec3<f32>(struts[j + 4u], struts[j + 5u], struts[j + 6u])) - struts[j + 3u];
        if (d < best) {
            best = d;
        }
    }
    var d2 = 0.0;
    var zeta = 0.0;
    var found = false;
    let ts = params.tri_start;
    for (var i = lists[ts + k]; i < lists[ts + k + 1u]; i = i + 1u) {
        let t = lists[params.tri_items + i] * 16u;
        // A triangle whose plane is farther than the closest so far (less its rounding)
        // cannot be closer.
        if (found) {
            let pd = p.x * tris[t + 12u] + p.y * tris[t + 13u] + p.z * tris[t + 14u] - tris[t + 15u];
            let slack = 1e-6 * (abs(p.x) + abs(p.y) + abs(p.z) + abs(tris[t + 15u]));
            let gap = abs(pd) - slack;
            if (gap > 0.0 && gap * gap > d2) {
                continue;
            }
        }
        let r = triangle_closest(p, vec3<f32>(tris[t], tris[t + 1u], tris[t + 2u]), vec3<f32>(tris[t + 4u], tris[t + 5u], tris[t + 6u]), vec3<f32>(tris[t + 8u], tris[t + 9u], tris[t + 10u]));
        if (!found || r.x < d2) {
            d2 = r.x;
            zeta = r.y * tris[t + 3u] + r.z * tris[t + 7u] + r.w * tris[t + 11u];
            found = true;
        }
    }
    if (found) {
        let shell = sqrt(d2) - zeta;
        if (shell < best) {
            best = shell;
        }
    }
    return best;
}

@compute @workgroup_size(64, 1, 1)
fn points(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) n: vec3<u32>) {
    let i = id.x + id.y * n.x * 64u;
    if (i >= params.count) {
        return;
    }
    out[i] = solid(vec3<f32>(pts[3u * i], pts[3u * i + 1u], pts[3u * i + 2u]));
}
