//! The two-pass 8-neighbour chamfer distance transform over a row-major grid: every cell's
//! distance to the nearest source cell in integer steps (`straight` along a row or column,
//! `diagonal` across), capped. Two sweeps instead of stamping a disc round every source, shared by
//! the controller's costmap (inflation, clearance cost) and the localizer's frontier search.

/// Distances from every cell of a `width` x `height` grid to the nearest cell for which `source`
/// is true, in units where a straight step costs `straight` and a diagonal one `diagonal`
/// (100 / 141 approximate Euclidean distance within 3%); at most `cap`.
pub fn chamfer_distance(
    width: usize,
    height: usize,
    source: impl Fn(usize) -> bool,
    straight: u32,
    diagonal: u32,
    cap: u32,
) -> Vec<u32> {
    let (w, h) = (width, height);
    let mut d: Vec<u32> = (0..w * h).map(|k| if source(k) { 0 } else { cap }).collect();
    for r in 0..h {
        for c in 0..w {
            let k = r * w + c;
            let mut best = d[k];
            if c > 0 {
                best = best.min(d[k - 1].saturating_add(straight));
            }
            if r > 0 {
                best = best.min(d[k - w].saturating_add(straight));
                if c > 0 {
                    best = best.min(d[k - w - 1].saturating_add(diagonal));
                }
                if c + 1 < w {
                    best = best.min(d[k - w + 1].saturating_add(diagonal));
                }
            }
            d[k] = best.min(cap);
        }
    }
    for r in (0..h).rev() {
        for c in (0..w).rev() {
            let k = r * w + c;
            let mut best = d[k];
            if c + 1 < w {
                best = best.min(d[k + 1].saturating_add(straight));
            }
            if r + 1 < h {
                best = best.min(d[k + w].saturating_add(straight));
                if c + 1 < w {
                    best = best.min(d[k + w + 1].saturating_add(diagonal));
                }
                if c > 0 {
                    best = best.min(d[k + w - 1].saturating_add(diagonal));
                }
            }
            d[k] = best.min(cap);
        }
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distances_follow_straight_and_diagonal_steps_and_stop_at_the_cap() {
        // One source in the middle of a 5 x 5 grid.
        let d = chamfer_distance(5, 5, |k| k == 12, 100, 141, 1000);
        assert_eq!(d[12], 0);
        assert_eq!(d[13], 100);
        assert_eq!(d[18], 141);
        assert_eq!(d[14], 200);
        assert_eq!(d[24], 282);
        assert_eq!(d[4], 282);
        let capped = chamfer_distance(5, 5, |k| k == 12, 100, 141, 150);
        assert_eq!(capped[14], 150);
        assert!(chamfer_distance(3, 1, |_| false, 1, 1, 7).iter().all(|&v| v == 7));
    }
}
