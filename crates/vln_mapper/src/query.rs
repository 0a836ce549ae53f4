//! Label queries: K text embeddings against every cell's feature (a matrix product of the f16
//! features, widened to f32 a block at a time, with the embeddings), the best label per cell, and
//! the colour image of those labels.

use half::slice::HalfFloatSliceExt;
use ndarray::{linalg::general_mat_mul, ArrayView2, ArrayViewMut2};
use vln_core::{Cell, GridWindow, LabelGrid, LabelScore};

use crate::map::{VlMap, BLOCK_CELLS};
use crate::MapError;

/// Rows widened to f32 per matrix product (256 x 512 x 4 bytes = 512 KiB, inside L2).
const QUERY_ROWS: usize = 256;

/// A top-down RGB image of the map, one pixel per cell.
pub type SemanticImage = GridWindow<[u8; 3]>;

/// Colour of cells without a label (never observed or no feature yet).
pub const UNOBSERVED_COLOUR: [u8; 3] = [0, 0, 0];

/// A fixed, well-spread colour for label index `label` (golden-angle hues), the same in every run.
pub fn label_colour(label: u16) -> [u8; 3] {
    let hue = (f64::from(label) * 0.618_033_988_749_895).fract() * 6.0;
    let (s, v) = (0.65, if label % 2 == 0 { 0.95 } else { 0.75 });
    let c = v * s;
    let x = c * (1.0 - (hue % 2.0 - 1.0).abs());
    let (r, g, b) = match hue as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    let to_u8 = |f: f64| ((f + m) * 255.0).round().clamp(0.0, 255.0) as u8;
    [to_u8(r), to_u8(g), to_u8(b)]
}

/// The colour image of a label answer.
pub fn semantic_image(labels: &LabelGrid) -> SemanticImage {
    SemanticImage {
        frame: labels.frame,
        origin: labels.origin,
        width: labels.width,
        height: labels.height,
        data: labels.data.iter().map(|l| l.map_or(UNOBSERVED_COLOUR, |l| label_colour(l.label))).collect(),
    }
}

impl VlMap {
    /// The best of `labels` text embeddings (`labels x C`, row-major) for every cell with a
    /// feature, by dot product with the cell's mean feature, over the observed bounds
    /// (`None` for cells without a feature). Ties go to the lower label index.
    pub fn query(&self, embeddings: &[f32], labels: usize) -> Result<LabelGrid, MapError> {
        let per_slot = self.query_slots(embeddings, labels)?;
        let Some((lo, hi)) = self.bounds else {
            return Ok(LabelGrid::filled(self.frame, Cell { col: 0, row: 0 }, 0, 0, None));
        };
        let width = (hi.col - lo.col + 1) as u32;
        let height = (hi.row - lo.row + 1) as u32;
        let mut grid = LabelGrid::filled(self.frame, lo, width, height, None);
        for (slot, best) in per_slot.into_iter().enumerate() {
            let rec = self.arena.owner[slot] as usize;
            if let Some(v) = grid.get_mut(self.records[rec].cell) {
                *v = Some(best);
            }
        }
        Ok(grid)
    }

    /// The semantic colour image of a query (see [`VlMap::query`] and [`label_colour`]).
    pub fn semantic(&self, embeddings: &[f32], labels: usize) -> Result<SemanticImage, MapError> {
        Ok(semantic_image(&self.query(embeddings, labels)?))
    }

    /// The best label of each feature slot, in slot order.
    pub(crate) fn query_slots(&self, embeddings: &[f32], labels: usize) -> Result<Vec<LabelScore>, MapError> {
        let dim = self.arena.dim;
        if labels == 0 || labels > usize::from(u16::MAX) {
            return Err(MapError::QueryMismatch(format!("{labels} labels (need 1..=65535)")));
        }
        if embeddings.len() != labels * dim {
            return Err(MapError::QueryMismatch(format!(
                "{} values for {labels} labels of {dim} channels",
                embeddings.len()
            )));
        }
        if embeddings.iter().any(|v| !v.is_finite()) {
            return Err(MapError::QueryMismatch("embeddings hold NaN or infinite values".into()));
        }
        let text = ArrayView2::from_shape((labels, dim), embeddings)
            .map_err(|e| MapError::QueryMismatch(e.to_string()))?;
        let text_t = text.t();
        let mut wide = vec![0.0f32; QUERY_ROWS * dim];
        let mut scores = vec![0.0f32; QUERY_ROWS * labels];
        let mut out = Vec::with_capacity(self.arena.len);
        for (b, block) in self.arena.blocks.iter().enumerate() {
            let rows_in_block = (self.arena.len - b * BLOCK_CELLS).min(BLOCK_CELLS);
            for start in (0..rows_in_block).step_by(QUERY_ROWS) {
                let rows = (rows_in_block - start).min(QUERY_ROWS);
                block[start * dim..(start + rows) * dim].convert_to_f32_slice(&mut wide[..rows * dim]);
                let feats = ArrayView2::from_shape((rows, dim), &wide[..rows * dim])
                    .map_err(|e| MapError::QueryMismatch(e.to_string()))?;
                let mut dst = ArrayViewMut2::from_shape((rows, labels), &mut scores[..rows * labels])
                    .map_err(|e| MapError::QueryMismatch(e.to_string()))?;
                general_mat_mul(1.0, &feats, &text_t, 0.0, &mut dst);
                for row in scores[..rows * labels].chunks_exact(labels) {
                    let mut best = LabelScore { label: 0, score: row[0] };
                    for (i, &s) in row.iter().enumerate().skip(1) {
                        if s > best.score {
                            best = LabelScore { label: i as u16, score: s };
                        }
                    }
                    out.push(best);
                }
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colours_are_distinct_for_the_default_label_count() {
        let colours: Vec<_> = (0..41u16).map(label_colour).collect();
        for i in 0..colours.len() {
            for j in 0..i {
                assert_ne!(colours[i], colours[j], "labels {i} and {j}");
            }
            assert_ne!(colours[i], UNOBSERVED_COLOUR);
        }
    }
}
