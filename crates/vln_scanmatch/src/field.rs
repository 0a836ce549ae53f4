use vln_core::{Cell, GridWindow, MapFrame, Occupancy, OccupancyGrid};

/// How likely a scan point is at each cell of an occupancy window: exp(-d^2 / 2 sigma^2) of the
/// distance d from the cell to the nearest obstacle cell (0 beyond 3 sigma), as Olson's lookup
/// table and AMCL's likelihood field; read with bilinear interpolation, so Gauss-Newton has a
/// gradient between cell centres. Cells the map has not observed are unknown (NaN inside): a
/// point there is no evidence either way, so the matcher leaves it out of the score.
#[derive(Debug, Clone, PartialEq)]
pub struct LikelihoodField {
    frame: MapFrame,
    origin: Cell,
    width: usize,
    height: usize,
    values: Vec<f32>,
}

impl LikelihoodField {
    /// The field of `grid`'s obstacle cells.
    pub fn from_occupancy(grid: &OccupancyGrid, sigma_m: f64) -> Self {
        let (width, height) = (grid.width as usize, grid.height as usize);
        let res = grid.frame.resolution_m;
        let reach = (3.0 * sigma_m / res).ceil() as i64;
        // The kernel once: each obstacle cell stamps it, keeping the largest value per cell.
        let mut kernel = Vec::new();
        for dr in -reach..=reach {
            for dc in -reach..=reach {
                let d2 = ((dr * dr + dc * dc) as f64) * res * res;
                let value = (-d2 / (2.0 * sigma_m * sigma_m)).exp();
                if d2.sqrt() <= 3.0 * sigma_m {
                    kernel.push((dc, dr, value as f32));
                }
            }
        }
        let mut values: Vec<f32> =
            grid.data.iter().map(|o| if *o == Occupancy::Unknown { f32::NAN } else { 0.0 }).collect();
        for (i, _) in grid.data.iter().enumerate().filter(|(_, o)| **o == Occupancy::Obstacle) {
            let (c, r) = ((i % width) as i64, (i / width) as i64);
            for &(dc, dr, value) in &kernel {
                let (cc, rr) = (c + dc, r + dr);
                if cc >= 0 && rr >= 0 && (cc as usize) < width && (rr as usize) < height {
                    let slot = &mut values[rr as usize * width + cc as usize];
                    // f32::max keeps the number over an unknown neighbour's NaN: near an obstacle
                    // is evidence even where no ray has passed.
                    *slot = slot.max(value);
                }
            }
        }
        Self { frame: grid.frame, origin: grid.origin, width, height, values }
    }

    /// The field of a window of obstacle hits (the mapper's obstacle points per cell, `None` where
    /// the map has not observed the cell): the counts
    /// blurred by a Gaussian of `sigma_m`, each value divided by the largest within 3 sigma. Depth
    /// noise spreads a wall over several cells, all of them obstacles: a field of obstacle cells
    /// is flat across that band and lets a scan slide in it, while the blurred hits peak where the
    /// points are densest, on the surface, whatever the number of points a wall got.
    pub fn from_hits(hits: &GridWindow<Option<u32>>, sigma_m: f64) -> Self {
        let (width, height) = (hits.width as usize, hits.height as usize);
        let res = hits.frame.resolution_m;
        let reach = (3.0 * sigma_m / res).ceil() as i64;
        let kernel: Vec<f64> = (-reach..=reach)
            .map(|d| (-((d as f64 * res).powi(2)) / (2.0 * sigma_m * sigma_m)).exp())
            .collect();
        let counts: Vec<f64> = hits.data.iter().map(|n| f64::from(n.unwrap_or(0))).collect();
        let along_rows = convolve(&counts, width, height, &kernel, reach, true);
        let blurred = convolve(&along_rows, width, height, &kernel, reach, false);
        let peak = local_max(&blurred, width, height, reach);
        let values = blurred
            .iter()
            .zip(&peak)
            .zip(&hits.data)
            .map(|((&b, &m), observed)| match (observed, m > 0.0) {
                (_, true) => (b / m).min(1.0) as f32,
                (Some(_), false) => 0.0,
                (None, false) => f32::NAN,
            })
            .collect();
        Self { frame: hits.frame, origin: hits.origin, width, height, values }
    }

    /// Cell edge, metres.
    pub fn resolution_m(&self) -> f64 {
        self.frame.resolution_m
    }

    /// Continuous cell coordinates of a point of the map's frame (cell centres at integers).
    fn cell_coords(&self, point_in_map: [f64; 2]) -> [f64; 2] {
        let [mx, my] = self.frame.map_from_odom(point_in_map);
        let res = self.frame.resolution_m;
        [mx / res - 0.5 - f64::from(self.origin.col), my / res - 0.5 - f64::from(self.origin.row)]
    }

    /// The cell (column, row within the field) holding a point of the map's frame.
    pub(crate) fn cell_index(&self, point_in_map: [f64; 2]) -> (i64, i64) {
        let [u, v] = self.cell_coords(point_in_map);
        (u.round() as i64, v.round() as i64)
    }

    /// The cell's value; NaN when unknown (never observed, or outside the window).
    pub(crate) fn at(&self, col: i64, row: i64) -> f64 {
        if col < 0 || row < 0 || col as usize >= self.width || row as usize >= self.height {
            return f64::NAN;
        }
        f64::from(self.values[row as usize * self.width + col as usize])
    }

    /// The value of the cell holding the point (no interpolation: the correlative search); `None`
    /// where unknown.
    pub fn nearest(&self, point_in_map: [f64; 2]) -> Option<f64> {
        let (c, r) = self.cell_index(point_in_map);
        let v = self.at(c, r);
        (!v.is_nan()).then_some(v)
    }

    /// The interpolated value at a point and its gradient along the frame's x and y, per metre;
    /// `None` when any of the four cells around it is unknown.
    pub fn value_and_gradient(&self, point_in_map: [f64; 2]) -> Option<(f64, [f64; 2])> {
        let [u, v] = self.cell_coords(point_in_map);
        let (c0, r0) = (u.floor(), v.floor());
        let (fu, fv) = (u - c0, v - r0);
        let (c, r) = (c0 as i64, r0 as i64);
        let (v00, v10, v01, v11) =
            (self.at(c, r), self.at(c + 1, r), self.at(c, r + 1), self.at(c + 1, r + 1));
        if [v00, v10, v01, v11].iter().any(|v| v.is_nan()) {
            return None;
        }
        let value =
            v00 * (1.0 - fu) * (1.0 - fv) + v10 * fu * (1.0 - fv) + v01 * (1.0 - fu) * fv + v11 * fu * fv;
        let d_du = (v10 - v00) * (1.0 - fv) + (v11 - v01) * fv;
        let d_dv = (v01 - v00) * (1.0 - fu) + (v11 - v10) * fu;
        let res = self.frame.resolution_m;
        // Columns grow with x, rows against y (map_from_odom).
        Some((value, [d_du / res, -d_dv / res]))
    }
}

/// One pass of a separable convolution, along rows (`horizontal`) or columns; zero outside.
fn convolve(
    data: &[f64],
    width: usize,
    height: usize,
    kernel: &[f64],
    reach: i64,
    horizontal: bool,
) -> Vec<f64> {
    let mut out = vec![0.0; data.len()];
    for r in 0..height {
        for c in 0..width {
            let mut sum = 0.0;
            for (k, weight) in kernel.iter().enumerate() {
                let d = k as i64 - reach;
                let (cc, rr) = if horizontal { (c as i64 + d, r as i64) } else { (c as i64, r as i64 + d) };
                if cc >= 0 && rr >= 0 && (cc as usize) < width && (rr as usize) < height {
                    sum += weight * data[rr as usize * width + cc as usize];
                }
            }
            out[r * width + c] = sum;
        }
    }
    out
}

/// The largest value within `reach` cells (a square) of each cell, by two separable passes.
fn local_max(data: &[f64], width: usize, height: usize, reach: i64) -> Vec<f64> {
    let pass = |input: &[f64], horizontal: bool| {
        let mut out = vec![0.0f64; input.len()];
        for r in 0..height {
            for c in 0..width {
                let mut m = 0.0f64;
                for d in -reach..=reach {
                    let (cc, rr) =
                        if horizontal { (c as i64 + d, r as i64) } else { (c as i64, r as i64 + d) };
                    if cc >= 0 && rr >= 0 && (cc as usize) < width && (rr as usize) < height {
                        m = m.max(input[rr as usize * width + cc as usize]);
                    }
                }
                out[r * width + c] = m;
            }
        }
        out
    };
    pass(&pass(data, true), false)
}
