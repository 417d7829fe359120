// The foam's fast path on the GPU: the CPU gathers, per 8×8-pixel tile, the seeds that can be
// closest in it and the Voronoi edges of each that pass near it (`foam::slice`); one
// invocation per pixel then counts its solid samples: closest candidate, then a beam test
// against that cell's edges — Algorithm 1's semantics, in f32, with the doubt test of the
// CPU's `foam::slice::solid_or_doubt`: a sample within `doubt_margin` of a bisector or of a
// beam's surface or end makes the pixel's count −1, and the CPU counts that pixel in f64,
// so both give the same bytes.

struct Params {
    ox: f32,          // x, y of the sample grid's origin (mm)
    oy: f32,
    sub: f32,         // sample spacing (pixel / s), mm
    z: f32,
    tau: f32,         // τ, the beams' radius (mm)
    s: u32,           // samples per pixel along each axis (≤ 5: a pixel's mask is one u32)
    n_tiles: u32,
    wg_x: u32,        // workgroups along x of the dispatch (tile = wg.y · wg_x + wg.x)
    off_cands: u32,   // word offsets into `data`
    off_edges: u32,
    off_masks: u32,
    pad: u32,
};

@group(0) @binding(0) var<uniform> params: Params;
// tiles: [x0 px, y0 px, first candidate, candidates] ×4 words;
// candidates: [seed x, y, z, first edge, edges, -, -, -] ×8 words;
// edges (relative to their seed): [c x, y, z, t0, d x, y, z, t1] ×8 words;
// masks: one word per pixel of each tile (bit sy·s + sx: sample inside the part).
@group(0) @binding(1) var<storage, read> data: array<u32>;
// Solid samples per pixel, 64 per tile (row-major in the tile); −1: doubted, for the CPU.
@group(0) @binding(2) var<storage, read_write> counts: array<f32>;

fn vec_at(o: u32) -> vec3<f32> {
    return vec3<f32>(bitcast<f32>(data[o]), bitcast<f32>(data[o + 1u]), bitcast<f32>(data[o + 2u]));
}

fn len2(v: vec3<f32>) -> f32 {
    return v.x * v.x + v.y * v.y + v.z * v.z;
}

@compute @workgroup_size(8, 8, 1)
fn tiles(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) l: vec3<u32>) {
    let t = wg.y * params.wg_x + wg.x;
    if (t >= params.n_tiles) {
        return;
    }
    let k = t * 64u + l.y * 8u + l.x;
    let mask = data[params.off_masks + k];
    let px = data[t * 4u] + l.x;
    let py = data[t * 4u + 1u] + l.y;
    let c0 = data[t * 4u + 2u];
    let cn = data[t * 4u + 3u];
    let s = params.s;
    var n = 0u;
    var doubt = false;
    for (var sy = 0u; sy < s; sy++) {
        for (var sx = 0u; sx < s; sx++) {
            if ((mask & (1u << (sy * s + sx))) == 0u) {
                continue;
            }
            let q = vec3<f32>(
                params.ox + (f32(px * s + sx) + 0.5) * params.sub,
                params.oy + (f32(py * s + sy) + 0.5) * params.sub,
                params.z,
            );
            // foam::slice::doubt_margin, with origin_mag
            let aq = abs(q);
            let om = max(abs(params.ox), abs(params.oy));
            let m = 1e-6 * (1.0 + max(aq.x, max(aq.y, aq.z)) + om);
            var best = 3.4e38;
            var second = 3.4e38;
            var bi = 0u;
            for (var i = 0u; i < cn; i++) {
                let d = len2(vec_at(params.off_cands + (c0 + i) * 8u) - q);
                if (d < best) {
                    second = best;
                    best = d;
                    bi = i;
                } else if (d < second) {
                    second = d;
                }
            }
            if (cn > 1u && second - best <= 4.0 * m * sqrt(second) + 1e-6 * second) {
                doubt = true;
                continue;
            }
            let cand = params.off_cands + (c0 + bi) * 8u;
            let qr = q - vec_at(cand);
            let e0 = data[cand + 3u];
            let en = data[cand + 4u];
            let inner = params.tau - m;
            let outer = params.tau + m;
            var on = false;
            var near = false;
            for (var j = 0u; j < en; j++) {
                let e = params.off_edges + (e0 + j) * 8u;
                let c = vec_at(e);
                let d = vec_at(e + 4u);
                let t0 = bitcast<f32>(data[e + 3u]);
                let t1 = bitcast<f32>(data[e + 7u]);
                let tt = dot(qr - c, d);
                if (tt < t0 - m || tt > t1 + m) {
                    continue;
                }
                let r2 = len2(qr - c - tt * d);
                if (r2 > outer * outer) {
                    continue;
                }
                if (tt >= t0 + m && tt <= t1 - m && inner > 0.0 && r2 <= inner * inner) {
                    on = true;
                    break;
                }
                near = true;
            }
            if (on) {
                n += 1u;
            } else if (near) {
                doubt = true;
            }
        }
    }
    if (doubt) {
        counts[k] = -1.0;
        return;
    }
    counts[k] = f32(n);
}
