//! Seeds: a virtual grid of coarse cells, each subdivided by the density (Algorithm 3,
//! SubdivideCell), with a 32-bit integer hash of the cell coordinate and a global seed —
//! the same integer arithmetic as `shaders/foam.wgsl`, so both sides draw the same foam.
//!
//! The subdivision is walked without a stack: a node is (level, integer coordinates at that
//! level); its parent is the coordinates shifted right, its child index the low bits. The
//! walk visits leaves in the same order on CPU and GPU.

use glam::{IVec3, Vec3};

/// PCG-style 32-bit integer hash (Jarzynski & Olano 2020, "pcg").
#[inline]
pub fn hash(v: u32) -> u32 {
    let state = v.wrapping_mul(747796405).wrapping_add(2891336453);
    let word = ((state >> ((state >> 28) + 4)) ^ state).wrapping_mul(277803737);
    (word >> 22) ^ word
}

/// Hash of a cell at a subdivision level, under the global seed.
#[inline]
pub fn cell_hash(c: IVec3, level: u32, seed: u32) -> u32 {
    hash(c.x as u32 ^ hash(c.y as u32 ^ hash(c.z as u32 ^ hash(level ^ hash(seed)))))
}

/// The n-th uniform number in [0, 1) of a cell's stream (24 bits, exact in f32).
#[inline]
pub fn unit(key: u32, n: u32) -> f32 {
    (hash(key ^ hash(n)) >> 8) as f32 * (1.0 / 16_777_216.0)
}

/// The seeds of coarse cell `cell` (size `l0` mm, the grid anchored at the origin), for a
/// density `rho` in seeds/mm³, clamped below at 1/l0³ so every coarse cell has a seed.
pub fn cell_seeds(
    cell: IVec3,
    l0: f32,
    seed: u32,
    rho: &impl Fn(Vec3) -> f32,
    out: &mut Vec<Vec3>,
) {
    let rho_min = 1.0 / (l0 * l0 * l0);
    let mut level = 0u32;
    let mut c = cell; // coordinates at `level`, in cells of size l0 / 2^level
    loop {
        let l = l0 / (1u32 << level) as f32;
        let center = (c.as_vec3() + Vec3::splat(0.5)) * l;
        let t = l * l * l * rho(center).max(rho_min);
        let leaf = t <= 8.0 || level >= 12;
        if leaf {
            leaf_seeds(c, level, l, t, seed, out);
        } else {
            // Descend to the first child.
            level += 1;
            c *= 2;
            continue;
        }
        // Next node: the next sibling, climbing while this was the last child.
        loop {
            if level == 0 {
                return;
            }
            let bits = (c.x & 1) | ((c.y & 1) << 1) | ((c.z & 1) << 2);
            if bits < 7 {
                let nb = bits + 1;
                c = IVec3::new(
                    (c.x & !1) | (nb & 1),
                    (c.y & !1) | ((nb >> 1) & 1),
                    (c.z & !1) | ((nb >> 2) & 1),
                );
                break;
            }
            c = IVec3::new(c.x >> 1, c.y >> 1, c.z >> 1);
            level -= 1;
        }
    }
}

/// Lines 4–10 of SubdivideCell: ⌊t⌋ distinct children by a random permutation, plus one more
/// with probability t − ⌊t⌋; one uniform seed in each chosen child.
fn leaf_seeds(c: IVec3, level: u32, l: f32, t: f32, seed: u32, out: &mut Vec<Vec3>) {
    let key = cell_hash(c, level, seed);
    let mut perm = [0u32, 1, 2, 3, 4, 5, 6, 7];
    for i in (1..8u32).rev() {
        let j = (hash(key ^ hash(100 + i)) % (i + 1)) as usize;
        perm.swap(i as usize, j);
    }
    let n_min = t.floor() as u32;
    let extra = unit(key, 200) < t - n_min as f32;
    let count = (n_min + extra as u32).min(8);
    let half = 0.5 * l;
    let base = c.as_vec3() * l;
    for (i, &child) in perm.iter().enumerate().take(count as usize) {
        let i = i as u32;
        let off = Vec3::new(
            (child & 1) as f32,
            ((child >> 1) & 1) as f32,
            ((child >> 2) & 1) as f32,
        ) * half;
        let r = Vec3::new(unit(key, 3 * i), unit(key, 3 * i + 1), unit(key, 3 * i + 2));
        out.push(base + off + r * half);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_seed_per_coarse_cell_at_the_minimum_density() {
        let mut s = Vec::new();
        for x in -3..3 {
            for y in -3..3 {
                s.clear();
                cell_seeds(IVec3::new(x, y, 7), 3.0, 42, &|_| 0.0, &mut s);
                assert_eq!(s.len(), 1);
                let cmin = IVec3::new(x, y, 7).as_vec3() * 3.0;
                assert!(s[0].cmpge(cmin).all() && s[0].cmplt(cmin + 3.0).all());
            }
        }
    }

    #[test]
    fn deterministic_and_seed_dependent() {
        let (mut a, mut b, mut c) = (Vec::new(), Vec::new(), Vec::new());
        cell_seeds(IVec3::new(1, 2, 3), 3.0, 7, &|_| 0.5, &mut a);
        cell_seeds(IVec3::new(1, 2, 3), 3.0, 7, &|_| 0.5, &mut b);
        cell_seeds(IVec3::new(1, 2, 3), 3.0, 8, &|_| 0.5, &mut c);
        assert_eq!(a, b);
        assert_ne!(a, c);
    }
}
