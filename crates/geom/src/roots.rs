//! Bracketed scalar root finding, shared by the methods' searches (tpms's samples of its
//! zero set, octet's uniform volume fraction).

/// Where in [lo, hi] the increasing function `f` crosses zero, given f(lo) = `f_lo` < 0 <
/// `f_hi` = f(hi): regula falsi with the Illinois rule (the kept end's value halved when the
/// same end moves twice running), which keeps the root bracketed as bisection does but
/// converges superlinearly — a handful of evaluations where bisection takes tens.
///
/// Returns the first estimate with |f| ≤ `f_tol`; the bracket's middle once it is `x_tol`
/// wide (or the false position falls outside it); else the estimate of the `max_evals`-th
/// evaluation. An end already on the far side of zero (f_lo ≥ 0, f_hi ≤ 0) is returned.
pub fn illinois(
    mut f: impl FnMut(f64) -> f64,
    (mut lo, mut f_lo): (f64, f64),
    (mut hi, mut f_hi): (f64, f64),
    f_tol: f64,
    x_tol: f64,
    max_evals: usize,
) -> f64 {
    let mut x = 0.5 * (lo + hi);
    // Which end moved last: −1 the low one, +1 the high one.
    let mut side = 0i8;
    for _ in 0..max_evals {
        if f_lo >= 0.0 {
            return lo;
        }
        if f_hi <= 0.0 {
            return hi;
        }
        x = (lo * f_hi - hi * f_lo) / (f_hi - f_lo);
        if !(x > lo && x < hi) || hi - lo <= x_tol {
            return 0.5 * (lo + hi);
        }
        let fx = f(x);
        if fx.abs() <= f_tol {
            return x;
        }
        if fx < 0.0 {
            (lo, f_lo) = (x, fx);
            if side == -1 {
                f_hi *= 0.5;
            }
            side = -1;
        } else {
            (hi, f_hi) = (x, fx);
            if side == 1 {
                f_lo *= 0.5;
            }
            side = 1;
        }
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The cube root of 2 (x³ − 2 on [0, 2]) to 1e-12 in far fewer evaluations than the 41
    /// bisection needs; an affine function in one step; an end past zero returned as is.
    #[test]
    fn roots_are_found_bracketed_and_fast() {
        let mut evals = 0;
        let r = illinois(
            |x| {
                evals += 1;
                x * x * x - 2.0
            },
            (0.0, -2.0),
            (2.0, 6.0),
            1e-12,
            1e-15,
            100,
        );
        assert!((r - 2f64.cbrt()).abs() < 1e-12, "{r}");
        assert!(evals < 15, "{evals}");
        let r = illinois(
            |x| 3.0 * x - 1.0,
            (0.0, -1.0),
            (1.0, 2.0),
            1e-15,
            1e-15,
            100,
        );
        assert!((r - 1.0 / 3.0).abs() < 1e-15, "{r}");
        assert_eq!(illinois(|x| x, (0.5, 0.5), (1.0, 1.0), 0.0, 0.0, 10), 0.5);
    }
}
