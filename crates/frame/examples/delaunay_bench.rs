//! Delaunay throughput: N uniform random points in the unit cube (the same generator as
//! `examples/bench/delaunay_scipy.py`, so both tetrahedralise the same points).
//!
//! `cargo run --release -p frame --example delaunay_bench -- 100000 1000000`

use frame::delaunay::Delaunay;
use std::time::Instant;

/// The PCG-style LCG both benchmarks share: x ← a·x + c mod 2⁶⁴, the top 53 bits as [0, 1).
fn points(n: usize) -> Vec<[f64; 3]> {
    let mut s: u64 = 12345;
    let mut u = move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n).map(|_| [u(), u(), u()]).collect()
}

fn main() {
    let sizes: Vec<usize> = std::env::args()
        .skip(1)
        .map(|a| a.parse().expect("a number of points"))
        .collect();
    for n in if sizes.is_empty() {
        vec![100_000]
    } else {
        sizes
    } {
        let p = points(n);
        let t = Instant::now();
        let d = Delaunay::new(&p).expect("random points span space");
        let s = t.elapsed().as_secs_f64();
        println!(
            "{n} points: {} tetrahedra, {} hull faces in {s:.3} s = {:.0} points/s",
            d.tets.len(),
            d.hull.len(),
            n as f64 / s
        );
    }
}
