//! Sizes counted before any work: each grid, lattice and stack a run will allocate is counted
//! from the part's box and the options, checked against its bound, and refused with the size
//! it would need and the option that lowers it — not met later by an abort, a hang or a
//! kernel's OOM kill.
//!
//! Counts are f64: a product of three axes of a huge box (a mesh with one coordinate at 10¹⁹)
//! saturates towards infinity instead of wrapping, as a `usize` product does in release
//! builds and slips under its check. The counts are exact below 2⁵³, far above any bound.

/// One thing a run would allocate.
#[derive(Clone, Debug, PartialEq)]
pub struct Need {
    /// What it is, as the user knows it ("slices × pixels", "the octet lattice's cells").
    pub what: String,
    /// How many items it would hold.
    pub count: f64,
    /// The most it may hold.
    pub limit: f64,
    /// Bytes per item, for the message (an estimate).
    pub bytes_each: f64,
    /// Which option lowers it ("use a larger --pixel-size").
    pub lower: String,
}

impl Need {
    /// `what` of `count` items of `bytes_each` bytes, at most `limit`; `lower` says how to
    /// shrink it.
    pub fn new(what: &str, count: f64, limit: f64, bytes_each: f64, lower: &str) -> Need {
        Need {
            what: what.into(),
            count,
            limit,
            bytes_each,
            lower: lower.into(),
        }
    }
}

/// A size over its bound.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error(
    "{what} would be {count} items (about {bytes}), more than the {limit} this run allows: {lower}",
    count = fmt_count(*count),
    limit = fmt_count(*limit),
    bytes = fmt_bytes(count * bytes_each)
)]
pub struct OverBudget {
    /// What it is.
    pub what: String,
    /// How many items it would hold (may be infinite).
    pub count: f64,
    /// Its bound.
    pub limit: f64,
    /// Bytes per item.
    pub bytes_each: f64,
    /// Which option lowers it.
    pub lower: String,
}

fn fmt_count(c: f64) -> String {
    if !c.is_finite() {
        "more than 10³⁰⁸".into()
    } else if c < 1e6 {
        format!("{c:.0}")
    } else {
        format!("{c:.2e}")
    }
}

fn fmt_bytes(b: f64) -> String {
    const UNITS: [&str; 7] = ["B", "kB", "MB", "GB", "TB", "PB", "EB"];
    if !b.is_finite() {
        return "beyond any memory".into();
    }
    let mut v = b;
    for u in UNITS {
        if v < 1000.0 {
            return format!("{v:.0} {u}");
        }
        v /= 1000.0;
    }
    format!("{b:.1e} B")
}

/// The first need over its bound (a NaN count is over: it comes from a non-finite box).
pub fn check(needs: &[Need]) -> Result<(), OverBudget> {
    match needs.iter().find(|n| n.count.is_nan() || n.count > n.limit) {
        Some(n) => Err(OverBudget {
            what: n.what.clone(),
            count: n.count,
            limit: n.limit,
            bytes_each: n.bytes_each,
            lower: n.lower.clone(),
        }),
        None => Ok(()),
    }
}

/// Points of a grid of `spacing` mm covering `size` mm on each axis: ∏ (⌈s / spacing⌉ + 1).
pub fn grid_points(size: [f64; 3], spacing: f64) -> f64 {
    size.iter()
        .map(|s| (s.max(0.0) / spacing).ceil() + 1.0)
        .product()
}

/// The part's box size, mm, as f64 (infinite where the box is not finite).
pub fn box_size(b: crate::Aabb) -> [f64; 3] {
    let s = b.size().as_dvec3().to_array();
    s.map(|x| if x.is_finite() { x } else { f64::INFINITY })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_huge_box_saturates_and_is_refused_naming_its_size_and_option() {
        let size = [20.0, 20.0, 1e19];
        let n = grid_points(size, 0.05);
        assert_eq!(n, 401.0 * 401.0 * 2e20 + 401.0 * 401.0);
        let e = check(&[
            Need::new("fine", 10.0, 100.0, 4.0, "-"),
            Need::new("the grid", n, 1e9, 4.0, "use a larger --pixel-size"),
        ])
        .unwrap_err();
        let s = e.to_string();
        assert!(s.starts_with("the grid would be 3.22e25 items"), "{s}");
        assert!(s.contains("use a larger --pixel-size"), "{s}");
        let inf = grid_points([f64::INFINITY; 3], 1.0);
        assert!(check(&[Need::new("x", inf, 1.0, 1.0, "-")]).is_err());
        assert!(check(&[Need::new("x", f64::NAN, 1.0, 1.0, "-")]).is_err());
        assert_eq!(check(&[Need::new("x", 1.0, 1.0, 1.0, "-")]), Ok(()));
        assert_eq!(fmt_bytes(1.25e14), "125 TB");
    }
}
