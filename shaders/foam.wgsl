// Procedural Voronoi foam, Algorithm 1 (EvalStructure) with Algorithm 2 (GatherSeeds) and a
// stackless walk of Algorithm 3 (SubdivideCell), one pixel of a slice per invocation.
// The CPU twin is `foam::eval::eval_reference`: the same integer hash and the same f32
// operations in the same order.

struct Params {
    cell: f32,
    radius: f32,
    density: f32,
    z: f32,
    seed: u32,
    nx: u32,
    ny: u32,
    max_seeds: u32,
};

@group(0) @binding(0) var<uniform> params: Params;
// x coordinates of the columns, then y coordinates of the rows.
@group(0) @binding(1) var<storage, read> coords: array<f32>;
// 1 solid, 0 void, 2 if the seed buffer overflowed (density too high for this kernel).
@group(0) @binding(2) var<storage, read_write> out: array<f32>;

const MAX_SEEDS: u32 = 512u;
const CLAIM_TOL: f32 = 1e-5;

fn pcg(v: u32) -> u32 {
    let state = v * 747796405u + 2891336453u;
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

fn cell_hash(c: vec3<i32>, level: u32, seed: u32) -> u32 {
    return pcg(bitcast<u32>(c.x) ^ pcg(bitcast<u32>(c.y) ^ pcg(bitcast<u32>(c.z) ^ pcg(level ^ pcg(seed)))));
}

fn unit(key: u32, n: u32) -> f32 {
    return f32(pcg(key ^ pcg(n)) >> 8u) * (1.0 / 16777216.0);
}

var<private> seeds: array<vec3<f32>, MAX_SEEDS>;
var<private> count: u32;
var<private> overflow: bool;

fn push(s: vec3<f32>) {
    if (count < MAX_SEEDS) {
        seeds[count] = s;
        count = count + 1u;
    } else {
        overflow = true;
    }
}

fn leaf_seeds(c: vec3<i32>, level: u32, l: f32, t: f32) {
    let key = cell_hash(c, level, params.seed);
    var perm = array<u32, 8>(0u, 1u, 2u, 3u, 4u, 5u, 6u, 7u);
    for (var i = 7u; i >= 1u; i = i - 1u) {
        let j = pcg(key ^ pcg(100u + i)) % (i + 1u);
        let tmp = perm[i];
        perm[i] = perm[j];
        perm[j] = tmp;
    }
    let n_min = u32(floor(t));
    var n = n_min;
    if (unit(key, 200u) < t - f32(n_min)) {
        n = n + 1u;
    }
    n = min(n, 8u);
    let half = 0.5 * l;
    let base = vec3<f32>(c) * l;
    for (var i = 0u; i < n; i = i + 1u) {
        let child = perm[i];
        let off = vec3<f32>(f32(child & 1u), f32((child >> 1u) & 1u), f32((child >> 2u) & 1u)) * half;
        let r = vec3<f32>(unit(key, 3u * i), unit(key, 3u * i + 1u), unit(key, 3u * i + 2u));
        push(base + off + r * half);
    }
}

// Stackless walk: a node is (level, coordinates at that level).
fn cell_seeds(cell: vec3<i32>) {
    let l0 = params.cell;
    let rho_min = 1.0 / (l0 * l0 * l0);
    var level = 0u;
    var c = cell;
    loop {
        let l = l0 / f32(1u << level);
        let t = l * l * l * max(params.density, rho_min);
        if (!(t <= 8.0 || level >= 12u)) {
            level = level + 1u;
            c = c * 2;
            continue;
        }
        leaf_seeds(c, level, l, t);
        var done = false;
        loop {
            if (level == 0u) {
                done = true;
                break;
            }
            let bits = (c.x & 1) | ((c.y & 1) << 1u) | ((c.z & 1) << 2u);
            if (bits < 7) {
                let nb = bits + 1;
                c = vec3<i32>((c.x & ~1) | (nb & 1), (c.y & ~1) | ((nb >> 1u) & 1), (c.z & ~1) | ((nb >> 2u) & 1));
                break;
            }
            c = vec3<i32>(c.x >> 1u, c.y >> 1u, c.z >> 1u);
            level = level - 1u;
        }
        if (done) {
            return;
        }
    }
}

fn len2(v: vec3<f32>) -> f32 {
    return v.x * v.x + v.y * v.y + v.z * v.z;
}

fn eval_structure(q: vec3<f32>) -> f32 {
    count = 0u;
    overflow = false;
    let cq = vec3<i32>(floor(q / params.cell));
    for (var k = -2; k <= 2; k = k + 1) {
        for (var j = -2; j <= 2; j = j + 1) {
            for (var i = -2; i <= 2; i = i + 1) {
                cell_seeds(cq + vec3<i32>(i, j, k));
            }
        }
    }
    var closest = 0u;
    var best = len2(seeds[0] - q);
    for (var s = 1u; s < count; s = s + 1u) {
        let d = len2(seeds[s] - q);
        if (d < best) {
            best = d;
            closest = s;
        }
    }
    let cs = vec3<i32>(floor(seeds[closest] / params.cell));
    for (var k = -2; k <= 2; k = k + 1) {
        for (var j = -2; j <= 2; j = j + 1) {
            for (var i = -2; i <= 2; i = i + 1) {
                let c = cs + vec3<i32>(i, j, k);
                let dc = abs(c - cq);
                if (max(dc.x, max(dc.y, dc.z)) > 2) {
                    cell_seeds(c);
                }
            }
        }
    }
    if (overflow) {
        return 2.0;
    }
    let tmp = seeds[0];
    seeds[0] = seeds[closest];
    seeds[closest] = tmp;
    let tau2 = params.radius * params.radius;
    let a = seeds[0];
    for (var i = 1u; i < count; i = i + 1u) {
        for (var j = i + 1u; j < count; j = j + 1u) {
            let u = seeds[i] - a;
            let v = seeds[j] - a;
            let w = cross(u, v);
            let ww = len2(w);
            if (ww <= 1e-12 * len2(u) * len2(v)) {
                continue;
            }
            let center = a + (len2(u) * cross(v, w) + len2(v) * cross(w, u)) / (2.0 * ww);
            let pl = center + w * (dot(q - center, w) / ww);
            if (len2(q - pl) > tau2) {
                continue;
            }
            let d0 = len2(a - pl);
            var claimed = false;
            for (var k = 1u; k < count; k = k + 1u) {
                if (k != i && k != j && d0 > len2(seeds[k] - pl) * (1.0 + CLAIM_TOL)) {
                    claimed = true;
                    break;
                }
            }
            if (!claimed) {
                return 1.0;
            }
        }
    }
    return 0.0;
}

@compute @workgroup_size(8, 8, 1)
fn slice(@builtin(global_invocation_id) id: vec3<u32>) {
    if (id.x >= params.nx || id.y >= params.ny) {
        return;
    }
    let q = vec3<f32>(coords[id.x], coords[params.nx + id.y], params.z);
    out[id.y * params.nx + id.x] = eval_structure(q);
}
