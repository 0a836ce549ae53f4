//! Sparse storage of the observed cells: a hash index cell -> record, the records in insertion
//! order, and the features of the cells that have any in a block arena of f16 (fixed-size blocks,
//! so memory grows with the observed area and never doubles on a grow).

use std::collections::HashMap;

use half::f16;
use half::slice::HalfFloatSliceExt;
use serde::{Deserialize, Serialize};
use vln_core::{Cell, MapFrame, Occupancy, OccupancyGrid};

use crate::{MapError, MapperConfig};

/// Feature slots per arena block: 1 MiB blocks at C = 512.
pub(crate) const BLOCK_CELLS: usize = 1024;

/// The most cells the map's bounding box may hold (410 m x 410 m at 5 cm): the occupancy and
/// semantic layers are dense over it, one byte and three a cell.
pub const MAX_MAP_CELLS: u64 = 1 << 26;
/// `CellRecord::feature_slot` of a cell without features.
pub(crate) const NO_FEATURE: u32 = u32::MAX;

/// What the map knows of one observed cell.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CellRecord {
    /// The cell.
    pub cell: Cell,
    /// Index of its running-mean feature in the arena, or `u32::MAX` when it has none yet.
    pub feature_slot: u32,
    /// Feature samples (depth pixels) averaged into the feature.
    pub feature_count: u32,
    /// Points seen between the floor margin and the robot's height.
    pub obstacle_points: u32,
    /// Points seen at floor height.
    pub floor_points: u32,
    /// Frames in which a ray to the floor passed over the cell.
    pub free_passes: u32,
    /// Lowest point seen, metres above the floor (`+inf` when only rays passed over it).
    pub min_z_m: f32,
    /// Highest point seen, metres above the floor (`-inf` when only rays passed over it).
    pub max_z_m: f32,
}

impl CellRecord {
    pub(crate) fn new(cell: Cell) -> Self {
        Self {
            cell,
            feature_slot: NO_FEATURE,
            feature_count: 0,
            obstacle_points: 0,
            floor_points: 0,
            free_passes: 0,
            min_z_m: f32::INFINITY,
            max_z_m: f32::NEG_INFINITY,
        }
    }

    /// The cell's state: obstacle once it has `min_obstacle_points` obstacle points (obstacle
    /// evidence wins), free when floor was seen in it or a ray passed over it to the floor.
    pub fn occupancy(&self, min_obstacle_points: u32) -> Occupancy {
        if self.obstacle_points >= min_obstacle_points {
            Occupancy::Obstacle
        } else if self.floor_points > 0 || self.free_passes > 0 {
            Occupancy::Free
        } else {
            Occupancy::Unknown
        }
    }
}

/// Fixed-size blocks of `BLOCK_CELLS` features of `dim` f16 values each.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct FeatureArena {
    pub(crate) dim: usize,
    pub(crate) blocks: Vec<Vec<f16>>,
    pub(crate) len: usize,
    /// Record index of each slot's cell.
    pub(crate) owner: Vec<u32>,
    /// The map's query revision when each slot's feature last changed (see
    /// [`crate::query::QueryCache`]): cached label scores of a slot are stale when this is newer.
    pub(crate) changed: Vec<u32>,
}

impl FeatureArena {
    pub(crate) fn new(dim: usize) -> Self {
        Self { dim, blocks: Vec::new(), len: 0, owner: Vec::new(), changed: Vec::new() }
    }

    fn push(&mut self, record: u32, revision: u32) -> u32 {
        let slot = self.len;
        if slot / BLOCK_CELLS >= self.blocks.len() {
            // Exactly one block: no doubling of capacity.
            let mut block = Vec::new();
            block.reserve_exact(BLOCK_CELLS * self.dim);
            self.blocks.push(block);
        }
        if let Some(block) = self.blocks.last_mut() {
            block.resize(block.len() + self.dim, f16::ZERO);
        }
        self.owner.push(record);
        self.changed.push(revision);
        self.len += 1;
        slot as u32
    }

    pub(crate) fn row(&self, slot: u32) -> &[f16] {
        let s = slot as usize;
        let start = (s % BLOCK_CELLS) * self.dim;
        &self.blocks[s / BLOCK_CELLS][start..start + self.dim]
    }

    pub(crate) fn row_mut(&mut self, slot: u32) -> &mut [f16] {
        let s = slot as usize;
        let start = (s % BLOCK_CELLS) * self.dim;
        &mut self.blocks[s / BLOCK_CELLS][start..start + self.dim]
    }

    fn bytes(&self) -> usize {
        self.blocks.iter().map(|b| b.capacity() * std::mem::size_of::<f16>()).sum::<usize>()
            + self.blocks.capacity() * std::mem::size_of::<Vec<f16>>()
            + (self.owner.capacity() + self.changed.capacity()) * std::mem::size_of::<u32>()
    }
}

/// Where the map's memory goes, computed from the allocated capacities of its structures.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MemoryReport {
    /// Observed cells (any evidence).
    pub observed_cells: usize,
    /// Cells holding a feature.
    pub feature_cells: usize,
    /// Bytes of the feature arena (blocks, slot owners and change stamps).
    pub feature_bytes: usize,
    /// Bytes of the cell records.
    pub record_bytes: usize,
    /// Bytes of the hash index (buckets and control bytes, as hashbrown lays them out).
    pub index_bytes: usize,
    /// All of the above: the map itself.
    pub total_bytes: usize,
    /// Bytes of the label scores cached for incremental queries (not part of the map; at most
    /// `query_cache_labels` x 4 bytes per feature cell).
    pub query_cache_bytes: usize,
}

impl MemoryReport {
    /// Total bytes per cell holding a feature (the figure to compare with C x 2 bytes).
    pub fn bytes_per_feature_cell(&self) -> f64 {
        self.total_bytes as f64 / self.feature_cells.max(1) as f64
    }
}

/// The visual-language map.
#[derive(Debug, Clone)]
pub struct VlMap {
    pub(crate) config: MapperConfig,
    pub(crate) frame: MapFrame,
    pub(crate) index: HashMap<Cell, u32>,
    pub(crate) records: Vec<CellRecord>,
    pub(crate) arena: FeatureArena,
    /// Inclusive bounds of the observed cells.
    pub(crate) bounds: Option<(Cell, Cell)>,
    /// Per-frame working memory, reused across frames; not part of the map's contents.
    pub(crate) scratch: crate::project::Scratch,
    /// Label scores of earlier queries, re-scored only where features changed since; not part of
    /// the map's contents.
    pub(crate) cache: crate::query::CacheCell,
}

impl PartialEq for VlMap {
    /// Same config, frame, cells (in the same order) and feature bits; the index follows from those.
    fn eq(&self, other: &Self) -> bool {
        self.config == other.config
            && self.frame == other.frame
            && self.records == other.records
            && self.bounds == other.bounds
            && self.arena.len == other.arena.len
            && self.arena.owner == other.arena.owner
            && (0..self.arena.len as u32).all(|s| {
                self.arena.row(s).iter().map(|v| v.to_bits()).eq(other
                    .arena
                    .row(s)
                    .iter()
                    .map(|v| v.to_bits()))
            })
    }
}

impl VlMap {
    /// An empty map.
    pub fn new(config: MapperConfig) -> Result<Self, MapError> {
        config.validate()?;
        let frame = config.map_frame()?;
        let dim = config.feature_dim;
        Ok(Self {
            config,
            frame,
            index: HashMap::new(),
            records: Vec::new(),
            arena: FeatureArena::new(dim),
            bounds: None,
            scratch: Default::default(),
            cache: Default::default(),
        })
    }

    /// The settings the map was made with.
    pub fn config(&self) -> &MapperConfig {
        &self.config
    }

    /// How cells relate to the odometry frame.
    pub fn frame(&self) -> MapFrame {
        self.frame
    }

    /// Feature channels C.
    pub fn feature_dim(&self) -> usize {
        self.arena.dim
    }

    /// Observed cells.
    pub fn observed_cells(&self) -> usize {
        self.records.len()
    }

    /// Cells holding a feature.
    pub fn feature_cells(&self) -> usize {
        self.arena.len
    }

    /// Inclusive (top-left, bottom-right) bounds of the observed cells, `None` for an empty map.
    pub fn bounds(&self) -> Option<(Cell, Cell)> {
        self.bounds
    }

    /// What the map holds for a cell, `None` when it was never observed.
    pub fn record(&self, cell: Cell) -> Option<&CellRecord> {
        self.index.get(&cell).and_then(|&i| self.records.get(i as usize))
    }

    /// All observed cells in the order they were first observed.
    pub fn records(&self) -> &[CellRecord] {
        &self.records
    }

    /// The running-mean feature of a cell (f32 copy), `None` when it has none.
    pub fn feature(&self, cell: Cell) -> Option<Vec<f32>> {
        let rec = self.record(cell)?;
        if rec.feature_slot == NO_FEATURE {
            return None;
        }
        let mut out = vec![0.0f32; self.arena.dim];
        self.arena.row(rec.feature_slot).convert_to_f32_slice(&mut out);
        Some(out)
    }

    /// The occupancy state of a cell (`Unknown` when never observed).
    pub fn occupancy(&self, cell: Cell) -> Occupancy {
        self.record(cell).map_or(Occupancy::Unknown, |r| r.occupancy(self.config.min_obstacle_points))
    }

    /// The record index of `cell`, inserting an empty record when it is new.
    /// Whether the bounding box may grow to take in `lo..=hi`.
    pub(crate) fn check_growth(&self, lo: Cell, hi: Cell) -> Result<(), MapError> {
        let (lo, hi) = match self.bounds {
            None => (lo, hi),
            Some((blo, bhi)) => (
                Cell { col: blo.col.min(lo.col), row: blo.row.min(lo.row) },
                Cell { col: bhi.col.max(hi.col), row: bhi.row.max(hi.row) },
            ),
        };
        check_extent(lo, hi)
    }

    pub(crate) fn record_index_or_insert(&mut self, cell: Cell) -> u32 {
        if let Some(&i) = self.index.get(&cell) {
            return i;
        }
        let i = self.records.len() as u32;
        self.records.push(CellRecord::new(cell));
        self.index.insert(cell, i);
        self.bounds = Some(match self.bounds {
            None => (cell, cell),
            Some((lo, hi)) => (
                Cell { col: lo.col.min(cell.col), row: lo.row.min(cell.row) },
                Cell { col: hi.col.max(cell.col), row: hi.row.max(cell.row) },
            ),
        });
        i
    }

    /// The feature slot of record `i`, allocating one when it has none.
    pub(crate) fn feature_slot_or_insert(&mut self, i: u32) -> u32 {
        let slot = self.records[i as usize].feature_slot;
        if slot != NO_FEATURE {
            return slot;
        }
        let slot = self.arena.push(i, self.cache.revision());
        self.records[i as usize].feature_slot = slot;
        slot
    }

    /// Marks a slot's feature as changed, so that cached label scores of it are recomputed.
    fn mark_changed(&mut self, slot: u32) {
        self.arena.changed[slot as usize] = self.cache.revision();
    }

    /// Averages `k` samples whose f32 sum is `sum` into record `i`'s feature: exactly the rule
    /// "first sample stored, then the mean over n + 1" applied sample by sample, because
    /// mean_{n+k} = mean_n + (sum - k mean_n) / (n + k), with n bounded by
    /// `feature_memory_frames` times k. `scratch` is a C-long buffer.
    pub(crate) fn add_feature_sum(&mut self, i: u32, sum: &[f32], k: u32, scratch: &mut [f32]) {
        if k == 0 {
            return;
        }
        let slot = self.feature_slot_or_insert(i);
        self.mark_changed(slot);
        let memory = self.config.feature_memory_frames;
        let rec = &mut self.records[i as usize];
        let n = rec.feature_count;
        rec.feature_count = n.saturating_add(k);
        // The mean weighs this frame at least k / (memory k + k) (see `feature_memory_frames`);
        // the count itself stays the true number of samples.
        let total = n.min(k.saturating_mul(memory)).saturating_add(k);
        let row = self.arena.row_mut(slot);
        if n == 0 {
            let inv = 1.0 / k as f32;
            for (s, &v) in scratch.iter_mut().zip(sum) {
                *s = v * inv;
            }
        } else {
            row.convert_to_f32_slice(scratch);
            let kf = k as f32;
            let inv = 1.0 / total as f32;
            for (m, &v) in scratch.iter_mut().zip(sum) {
                *m += (v - kf * *m) * inv;
            }
        }
        row.convert_from_f32_slice(scratch);
    }

    /// The memory the map holds, from the capacities of its allocations.
    pub fn memory(&self) -> MemoryReport {
        let feature_bytes = self.arena.bytes();
        let record_bytes = self.records.capacity() * std::mem::size_of::<CellRecord>();
        // hashbrown: buckets = next power of two >= capacity * 8 / 7; one entry plus one control
        // byte per bucket, plus a group of control bytes.
        let cap = self.index.capacity();
        let buckets = if cap == 0 { 0 } else { (cap * 8 / 7).next_power_of_two() };
        let index_bytes = buckets * (std::mem::size_of::<(Cell, u32)>() + 1) + if cap == 0 { 0 } else { 16 };
        MemoryReport {
            observed_cells: self.records.len(),
            feature_cells: self.arena.len,
            feature_bytes,
            record_bytes,
            index_bytes,
            total_bytes: feature_bytes + record_bytes + index_bytes,
            query_cache_bytes: self.cache.bytes(),
        }
    }

    /// The occupancy layer over the observed bounds (an empty 0 x 0 window for an empty map).
    pub fn occupancy_grid(&self) -> OccupancyGrid {
        let Some((lo, hi)) = self.bounds else {
            return OccupancyGrid::filled(self.frame, Cell { col: 0, row: 0 }, 0, 0, Occupancy::Unknown);
        };
        let width = (hi.col - lo.col + 1) as u32;
        let height = (hi.row - lo.row + 1) as u32;
        let mut grid = OccupancyGrid::filled(self.frame, lo, width, height, Occupancy::Unknown);
        let min_pts = self.config.min_obstacle_points;
        for rec in &self.records {
            if let Some(v) = grid.get_mut(rec.cell) {
                *v = rec.occupancy(min_pts);
            }
        }
        grid
    }

    /// Inserts a feature for a cell directly, as if `count` samples of value `feature` had been
    /// fused; for building maps by hand (tests, benches, tools).
    pub fn set_feature(&mut self, cell: Cell, feature: &[f32], count: u32) -> Result<(), MapError> {
        if feature.len() != self.arena.dim {
            return Err(MapError::FeatureMismatch(format!(
                "feature has {} values, the map holds {}",
                feature.len(),
                self.arena.dim
            )));
        }
        if count == 0 || feature.iter().any(|v| !v.is_finite()) {
            return Err(MapError::FeatureMismatch("need a finite feature and count >= 1".into()));
        }
        self.check_growth(cell, cell)?;
        let i = self.record_index_or_insert(cell);
        let slot = self.feature_slot_or_insert(i);
        self.mark_changed(slot);
        self.records[i as usize].feature_count = count;
        self.arena.row_mut(slot).convert_from_f32_slice(feature);
        Ok(())
    }
}

/// Whether the box `lo..=hi` holds at most [`MAX_MAP_CELLS`] cells.
pub(crate) fn check_extent(lo: Cell, hi: Cell) -> Result<(), MapError> {
    let cols = (i64::from(hi.col) - i64::from(lo.col) + 1).max(0) as u64;
    let rows = (i64::from(hi.row) - i64::from(lo.row) + 1).max(0) as u64;
    if cols.saturating_mul(rows) > MAX_MAP_CELLS {
        return Err(MapError::MapTooLarge { cols, rows, limit: MAX_MAP_CELLS });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn memory_per_feature_cell_is_within_budget_at_c512() {
        let config = MapperConfig::default();
        let c = config.feature_dim;
        let mut map = VlMap::new(config).unwrap();
        let feat = vec![0.1f32; c];
        // A 20 m x 20 m map: 400 x 400 cells.
        for row in 0..400 {
            for col in 0..400 {
                map.set_feature(Cell { col, row }, &feat, 1).unwrap();
            }
        }
        let m = map.memory();
        assert_eq!(m.feature_cells, 160_000);
        let per_cell = m.bytes_per_feature_cell();
        assert!(per_cell <= 1.25 * (c * 2) as f64, "{per_cell} bytes per cell, report {m:?}");
        assert!(per_cell >= (c * 2) as f64);
    }

    #[test]
    fn memory_grows_with_observed_cells_not_bounds() {
        let mut map = VlMap::new(MapperConfig::default()).unwrap();
        let feat = vec![0.0f32; 512];
        map.set_feature(Cell { col: -4000, row: -4000 }, &feat, 1).unwrap();
        map.set_feature(Cell { col: 4000, row: 4000 }, &feat, 1).unwrap();
        // Two cells 400 m apart: one arena block, not 6.4 10^7 cells.
        assert!(map.memory().total_bytes < 2 * BLOCK_CELLS * 512 * 2);
        assert_eq!(map.bounds(), Some((Cell { col: -4000, row: -4000 }, Cell { col: 4000, row: 4000 })));
        assert_eq!(map.observed_cells(), 2);
        // A cell that would make the box larger than MAX_MAP_CELLS is refused, the map unchanged.
        let e = map.set_feature(Cell { col: 4200, row: 4200 }, &feat, 1).unwrap_err();
        assert!(matches!(e, MapError::MapTooLarge { .. }), "{e}");
        assert_eq!(map.observed_cells(), 2);
    }

    /// The unit vector along channel `a` tilted towards channel `b` by `t`, at C = 512.
    fn tilted(a: usize, b: usize, t: f32) -> Vec<f32> {
        let mut v = vec![0.0f32; 512];
        v[a] = (1.0 - t * t).sqrt();
        v[b] = t;
        v
    }

    fn cosine(x: &[f32], y: &[f32]) -> f32 {
        let dot: f32 = x.iter().zip(y).map(|(a, b)| a * b).sum();
        let n = |v: &[f32]| v.iter().map(|a| a * a).sum::<f32>().sqrt();
        dot / (n(x) * n(y))
    }

    #[test]
    fn a_cell_seen_for_thousands_of_frames_keeps_learning() {
        let config = MapperConfig::default();
        let memory = config.feature_memory_frames;
        let mut map = VlMap::new(config).unwrap();
        let cell = Cell { col: 3, row: 4 };
        let i = map.record_index_or_insert(cell);
        let mut scratch = vec![0.0f32; 512];
        // 20000 frames of 40 samples each of one feature (40 of them summed), then another that
        // differs from it in channel 1 only (0.1 -> -0.1).
        let (a, b) = (tilted(0, 1, 0.1), tilted(0, 1, -0.1));
        let sum = |v: &[f32]| v.iter().map(|x| x * 40.0).collect::<Vec<f32>>();
        for _ in 0..20_000 {
            map.add_feature_sum(i, &sum(&a), 40, &mut scratch);
        }
        let before = map.feature(cell).unwrap();
        assert!(cosine(&before, &a) > 0.999);
        // One frame of the other still moves the cell (a plain mean over 20001 frames would move
        // channel 1 by 1e-5: under half an f16 ulp at 0.1, 3e-5, so lost).
        map.add_feature_sum(i, &sum(&b), 40, &mut scratch);
        let after = map.feature(cell).unwrap();
        assert!(after[1] < before[1], "the cell stopped changing: {} -> {}", before[1], after[1]);
        // As many frames of the other as its memory: the cell now holds mostly the new feature.
        for _ in 0..memory {
            map.add_feature_sum(i, &sum(&b), 40, &mut scratch);
        }
        let late = map.feature(cell).unwrap();
        assert!(cosine(&late, &b) > cosine(&late, &a), "the cell did not follow: {}", cosine(&late, &b));
        // The count is still the true number of samples.
        assert_eq!(map.records[i as usize].feature_count, 40 * (20_001 + memory));
    }

    #[test]
    fn within_its_memory_the_mean_is_the_plain_mean() {
        let mut map = VlMap::new(MapperConfig::default()).unwrap();
        let cell = Cell { col: 0, row: 0 };
        let i = map.record_index_or_insert(cell);
        let mut scratch = vec![0.0f32; 512];
        let (a, b) = (tilted(0, 1, 0.5), tilted(0, 1, -0.5));
        for (v, k) in [(&a, 30u32), (&b, 10), (&a, 20), (&b, 40)] {
            let sum: Vec<f32> = v.iter().map(|x| x * k as f32).collect();
            map.add_feature_sum(i, &sum, k, &mut scratch);
        }
        // (50 a + 50 b) / 100: channel 1 cancels, channel 0 keeps sqrt(0.75).
        let mean = map.feature(cell).unwrap();
        assert!(mean[1].abs() < 2e-3, "{}", mean[1]);
        assert!((mean[0] - 0.75f32.sqrt()).abs() < 2e-3, "{}", mean[0]);
    }
}
