//! Label queries: K text embeddings against every cell's feature (a matrix product of the f16
//! features, widened to f32 a few cells at a time, with the embeddings), the best label per cell,
//! and the colour image of those labels. Scores are cached per label between queries, so that a
//! repeated query only re-scores the cells whose features changed (the localizer asks the same
//! labels twice a second while a frame changes a few thousand cells).

use half::slice::HalfFloatSliceExt;
use ndarray::{linalg::general_mat_mul, ArrayView2, ArrayViewMut2};
use pulp::Simd;
use serde::Serialize;
use vln_core::{Cell, GridWindow, LabelGrid, LabelScore, QueryAnswer};

use std::sync::{Mutex, MutexGuard};

use crate::map::{FeatureArena, VlMap};
use crate::simd::SimdLevel;
use crate::MapError;

/// Rows widened to f32 per tile on the portable path (128 x 512 x 4 bytes = 256 KiB, inside L2).
const QUERY_ROWS: usize = 128;
/// Cells per register block of the AVX-512 scoring kernel.
const KERNEL_CELLS: usize = 4;
/// Labels per register block of the fixed-C kernel (4 x 5 accumulators: 20 of AVX-512's 32
/// registers; 20 labels, the node's default, in four blocks).
const FIXED_LABELS: usize = 5;
/// Slots whose scores are gathered before they are appended to the cached columns.
const SINK_BLOCK: usize = 256;
/// Cells and labels per register block on AVX2: 3 x 2 dot products of two accumulators each, 12
/// of its 16 registers; 20 labels in ten blocks.
const V3_CELLS: usize = 3;
const V3_LABELS: usize = 2;
/// Cells widened per group on AVX2 (two register blocks; 12 KiB of f32, inside L1).
const V3_GROUP: usize = 2 * V3_CELLS;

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
        Ok(self.query_scored(embeddings, labels, 0)?.best)
    }

    /// [`VlMap::query`], and every cell's score for the first `scored` labels (the same scores the
    /// best label was chosen from).
    pub fn query_scored(
        &self,
        embeddings: &[f32],
        labels: usize,
        scored: usize,
    ) -> Result<QueryAnswer, MapError> {
        if scored > labels {
            return Err(MapError::QueryMismatch(format!("{scored} labels to score of {labels}")));
        }
        let (per_slot, slot_scores) = self.query_slots(embeddings, labels, scored)?;
        let Some((lo, hi)) = self.bounds else {
            let best = LabelGrid::filled(self.frame, Cell { col: 0, row: 0 }, 0, 0, None);
            return Ok(QueryAnswer { best, scored, scores: Vec::new() });
        };
        let width = (hi.col - lo.col + 1) as u32;
        let height = (hi.row - lo.row + 1) as u32;
        let mut grid = LabelGrid::filled(self.frame, lo, width, height, None);
        let cells = grid.data.len();
        let mut scores = vec![f32::NAN; scored * cells];
        for (slot, best) in per_slot.into_iter().enumerate() {
            let rec = self.arena.owner[slot] as usize;
            if let Some(i) = grid.index_of(self.records[rec].cell) {
                grid.data[i] = Some(best);
                for l in 0..scored {
                    scores[l * cells + i] = slot_scores[slot * scored + l];
                }
            }
        }
        Ok(QueryAnswer { best: grid, scored, scores })
    }

    /// What the query cache holds and has done.
    pub fn query_cache_stats(&self) -> QueryCacheStats {
        self.cache.stats()
    }

    /// The semantic colour image of a query (see [`VlMap::query`] and [`label_colour`]).
    pub fn semantic(&self, embeddings: &[f32], labels: usize) -> Result<SemanticImage, MapError> {
        Ok(semantic_image(&self.query(embeddings, labels)?))
    }

    /// The best label of each feature slot, in slot order, and the scores of the first `scored`
    /// labels (slot after slot): from the cache of earlier queries' scores when every label fits
    /// in it (only changed cells and new labels are scored), else from scratch. Both give the same
    /// scores, from the same kernel.
    pub(crate) fn query_slots(
        &self,
        embeddings: &[f32],
        labels: usize,
        scored: usize,
    ) -> Result<(Vec<LabelScore>, Vec<f32>), MapError> {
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
        if labels <= self.config.query_cache_labels {
            if let Some(out) = self.query_cached(embeddings, labels, scored) {
                return Ok(out);
            }
        }
        let mut out = Vec::with_capacity(self.arena.len);
        let mut kept = Vec::with_capacity(self.arena.len * scored);
        self.score_slots(Slots::All(self.arena.len), embeddings, labels, &mut |_, row| {
            push_best(row, &mut out);
            kept.extend_from_slice(&row[..scored]);
        })?;
        Ok((out, kept))
    }

    /// [`VlMap::query_slots`] through the cache; `None` when the cache cannot answer (its
    /// revision counter is exhausted, after 4 billion queries).
    fn query_cached(
        &self,
        text: &[f32],
        labels: usize,
        scored: usize,
    ) -> Option<(Vec<LabelScore>, Vec<f32>)> {
        // Shapes were checked by the caller, so scoring cannot fail here; if it ever did, the
        // uncached path reports it.
        let dim = self.arena.dim;
        let n = self.arena.len;
        let mut guard = self.cache.lock();
        let cache = &mut *guard;
        if cache.revision == u32::MAX {
            return None;
        }
        cache.uses += 1;
        let now = cache.uses;
        // The column of each label, found by its embedding's bits, or made. The columns this
        // query finds are marked first, so that making a missing one evicts none of them; a
        // label repeated in the query finds the column made for its first occurrence.
        let keys: Vec<u64> = text.chunks_exact(dim).map(embedding_key).collect();
        for (embedding, &key) in text.chunks_exact(dim).zip(&keys) {
            if let Some(ci) = find_column(&cache.columns, key, embedding) {
                cache.columns[ci].last_use = now;
            }
        }
        let mut cols = Vec::with_capacity(labels);
        for (embedding, &key) in text.chunks_exact(dim).zip(&keys) {
            let ci = match find_column(&cache.columns, key, embedding) {
                Some(ci) => ci,
                None => {
                    let column = Column {
                        key,
                        embedding: embedding.to_vec(),
                        scores: Vec::new(),
                        valid_through: None,
                        last_use: now,
                    };
                    if cache.columns.len() < self.config.query_cache_labels {
                        cache.columns.push(column);
                        cache.columns.len() - 1
                    } else {
                        // labels <= capacity, so some column is not used by this query.
                        let ci = (0..cache.columns.len())
                            .filter(|&c| cache.columns[c].last_use != now)
                            .min_by_key(|&c| cache.columns[c].last_use)?;
                        cache.columns[ci] = column;
                        ci
                    }
                }
            };
            cols.push(ci);
        }
        // Bring each used column up to date: new columns on every slot, the others on the slots
        // changed since they were last scored; columns last scored together are scored together.
        let mut used = cols.clone();
        used.sort_unstable();
        used.dedup();
        let mut states: Vec<Option<u32>> = used.iter().map(|&c| cache.columns[c].valid_through).collect();
        states.sort_unstable();
        states.dedup();
        let mut changed = Vec::new();
        for state in states {
            let group: Vec<usize> =
                used.iter().copied().filter(|&c| cache.columns[c].valid_through == state).collect();
            let slots = match state {
                None => Slots::All(n),
                Some(seen) => {
                    changed.clear();
                    changed.extend((0..n as u32).filter(|&s| self.arena.changed[s as usize] > seen));
                    Slots::List(&changed)
                }
            };
            cache.scored += (slots.len() * group.len()) as u64;
            let group_text: Vec<f32> =
                group.iter().flat_map(|&c| cache.columns[c].embedding.iter().copied()).collect();
            let columns = &mut cache.columns;
            match slots {
                // Every slot, in order: the scores are appended (no pass to pre-fill them).
                // Rows are gathered a block at a time and appended column by column: a push per
                // score into 20 columns took a sixth of the kernel's time.
                Slots::All(_) => {
                    for &c in &group {
                        columns[c].scores.clear();
                        columns[c].scores.reserve_exact(n);
                    }
                    let k = group.len();
                    let mut block: Vec<f32> = Vec::with_capacity(SINK_BLOCK * k);
                    let flush = |block: &mut Vec<f32>, columns: &mut Vec<Column>| {
                        for (j, &c) in group.iter().enumerate() {
                            columns[c].scores.extend(block.iter().skip(j).step_by(k));
                        }
                        block.clear();
                    };
                    self.score_slots(slots, &group_text, k, &mut |_, row| {
                        block.extend_from_slice(row);
                        if block.len() == SINK_BLOCK * k {
                            flush(&mut block, columns);
                        }
                    })
                    .ok()?;
                    flush(&mut block, columns);
                }
                Slots::List(_) => {
                    // Slots added since the last scoring are among the changed ones.
                    for &c in &group {
                        columns[c].scores.resize(n, f32::NAN);
                    }
                    self.score_slots(slots, &group_text, group.len(), &mut |slot, row| {
                        for (&c, &score) in group.iter().zip(row) {
                            columns[c].scores[slot as usize] = score;
                        }
                    })
                    .ok()?;
                }
            }
        }
        // Changes from now on are stamped with a newer revision than the one these scores hold.
        for &c in &used {
            cache.columns[c].valid_through = Some(cache.revision);
        }
        cache.revision += 1;
        // The best label per slot, ties to the lower label index (as `push_best`); scores and
        // labels in separate arrays so that the loop vectorizes.
        let mut best_score = cache.columns[cols[0]].scores[..n].to_vec();
        let mut best_label = vec![0u16; n];
        for (l, &c) in cols.iter().enumerate().skip(1) {
            let l = l as u16;
            for ((b, bl), &score) in
                best_score.iter_mut().zip(&mut best_label).zip(&cache.columns[c].scores[..n])
            {
                let better = score > *b;
                *b = if better { score } else { *b };
                *bl = if better { l } else { *bl };
            }
        }
        let best = best_score
            .into_iter()
            .zip(best_label)
            .map(|(score, label)| LabelScore { label, score })
            .collect();
        let mut kept = vec![0.0f32; n * scored];
        for (l, &c) in cols.iter().enumerate().take(scored) {
            for (slot, &score) in cache.columns[c].scores[..n].iter().enumerate() {
                kept[slot * scored + l] = score;
            }
        }
        Some((best, kept))
    }

    /// Scores the features of `slots` against `labels` embeddings (`labels x C`, row-major) and
    /// hands each slot's row of scores to `sink`, in the order of `slots`.
    fn score_slots(
        &self,
        slots: Slots<'_>,
        text: &[f32],
        labels: usize,
        sink: &mut dyn FnMut(u32, &[f32]),
    ) -> Result<(), MapError> {
        self.score_slots_on(SimdLevel::active(), slots, text, labels, sink)
    }

    /// [`VlMap::score_slots`] on the `level` path (the portable one when the CPU lacks it).
    fn score_slots_on(
        &self,
        level: SimdLevel,
        slots: Slots<'_>,
        text: &[f32],
        labels: usize,
        sink: &mut dyn FnMut(u32, &[f32]),
    ) -> Result<(), MapError> {
        let dim = self.arena.dim;
        // Groups of a few cells: widen their f16 features into a cache-resident f32 buffer, score
        // them against every label with the SIMD kernel below (AVX-512 or AVX2 as
        // `SimdLevel::active` says; the same bits either way).
        #[cfg(target_arch = "x86_64")]
        if dim == FUSED_DIM {
            match level {
                SimdLevel::Avx512 => {
                    if let Some(simd) = pulp::x86::V4::try_new() {
                        simd.vectorize(ScoreWalk { simd, arena: &self.arena, slots, text, labels, sink });
                        return Ok(());
                    }
                }
                SimdLevel::Avx2 => {
                    if let Some(simd) = pulp::x86::V3::try_new() {
                        simd.vectorize(ScoreWalk { simd, arena: &self.arena, slots, text, labels, sink });
                        return Ok(());
                    }
                }
                SimdLevel::Portable => {}
            }
        }
        let _ = level;
        // Elsewhere (other C, the portable level): tiles widened to f32 and one matrix product
        // each (ndarray / matrixmultiply, its own run-time AVX2 / FMA kernels; its own order of
        // sums, so scores agree with the SIMD paths to rounding, not bit for bit).
        let shape = |e: ndarray::ShapeError| MapError::QueryMismatch(e.to_string());
        let text = ArrayView2::from_shape((labels, dim), text).map_err(shape)?;
        let text_t = text.t();
        let mut wide = vec![0.0f32; QUERY_ROWS * dim];
        let mut scores = vec![0.0f32; QUERY_ROWS * labels];
        for start in (0..slots.len()).step_by(QUERY_ROWS) {
            let rows = (slots.len() - start).min(QUERY_ROWS);
            for r in 0..rows {
                widen(self.arena.row(slots.get(start + r)), &mut wide[r * dim..(r + 1) * dim]);
            }
            let feats = ArrayView2::from_shape((rows, dim), &wide[..rows * dim]).map_err(shape)?;
            let mut dst =
                ArrayViewMut2::from_shape((rows, labels), &mut scores[..rows * labels]).map_err(shape)?;
            general_mat_mul(1.0, &feats, &text_t, 0.0, &mut dst);
            for r in 0..rows {
                sink(slots.get(start + r), &scores[r * labels..(r + 1) * labels]);
            }
        }
        Ok(())
    }
}

/// The feature slots a scoring pass covers.
#[derive(Debug, Clone, Copy)]
enum Slots<'a> {
    /// Slots `0..n`.
    All(usize),
    /// These slots.
    List(&'a [u32]),
}

impl Slots<'_> {
    fn len(&self) -> usize {
        match self {
            Slots::All(n) => *n,
            Slots::List(list) => list.len(),
        }
    }

    #[inline(always)]
    fn get(&self, i: usize) -> u32 {
        match self {
            Slots::All(_) => i as u32,
            Slots::List(list) => list[i],
        }
    }
}

/// Each row's best label (ties to the lower index) onto `out`.
#[inline(always)]
fn push_best(row: &[f32], out: &mut Vec<LabelScore>) {
    let mut best = LabelScore { label: 0, score: row[0] };
    for (i, &s) in row.iter().enumerate().skip(1) {
        if s > best.score {
            best = LabelScore { label: i as u16, score: s };
        }
    }
    out.push(best);
}

/// The cached column of an embedding (same bits), if any.
fn find_column(columns: &[Column], key: u64, embedding: &[f32]) -> Option<usize> {
    columns.iter().position(|c| {
        c.key == key && c.embedding.iter().map(|v| v.to_bits()).eq(embedding.iter().map(|v| v.to_bits()))
    })
}

/// A hash of an embedding's bits, to find its cached column quickly.
fn embedding_key(embedding: &[f32]) -> u64 {
    use std::hash::{Hash, Hasher};
    let mut h = std::collections::hash_map::DefaultHasher::new();
    for v in embedding {
        v.to_bits().hash(&mut h);
    }
    h.finish()
}

/// One label's scores against every feature slot, as of a map revision.
#[derive(Debug, Clone)]
struct Column {
    key: u64,
    embedding: Vec<f32>,
    /// Score of each slot (slot order); slots past its length were never scored.
    scores: Vec<f32>,
    /// The map revision whose features the scores hold; `None` before the first scoring.
    valid_through: Option<u32>,
    /// The cache's use counter when a query last used the column (least recently used goes).
    last_use: u64,
}

/// Scores of earlier queries, per label: the map stamps every changed feature slot with the
/// current revision, and each query moves the revision on, so a column needs re-scoring exactly
/// on the slots stamped after the revision it holds.
#[derive(Debug, Clone, Default)]
pub(crate) struct QueryCache {
    revision: u32,
    uses: u64,
    columns: Vec<Column>,
    /// (cell, label) scores computed through the cache so far.
    scored: u64,
}

/// What the query cache holds and has done (see `query_cache_labels` in [`crate::MapperConfig`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct QueryCacheStats {
    /// Label columns cached.
    pub columns: usize,
    /// (cell, label) scores computed by cached queries so far; a repeated query on an unchanged
    /// map adds nothing.
    pub scored: u64,
}

/// The cache inside the map: queries take `&self`, and the node answers them while it holds the
/// map, so the cache sits behind a mutex of its own.
#[derive(Debug, Default)]
pub(crate) struct CacheCell(Mutex<QueryCache>);

impl Clone for CacheCell {
    fn clone(&self) -> Self {
        Self(Mutex::new(self.lock().clone()))
    }
}

impl CacheCell {
    /// The cache; a query that panicked mid-update may have left columns half-scored, so a
    /// poisoned cache is emptied (the revision is kept: the stamps refer to it).
    fn lock(&self) -> MutexGuard<'_, QueryCache> {
        self.0.lock().unwrap_or_else(|poisoned| {
            let mut cache = poisoned.into_inner();
            cache.columns.clear();
            self.0.clear_poison();
            cache
        })
    }

    /// The revision that changes to the map are stamped with.
    pub(crate) fn revision(&mut self) -> u32 {
        match self.0.get_mut() {
            Ok(cache) => cache.revision,
            Err(poisoned) => poisoned.into_inner().revision,
        }
    }

    /// What the cache holds and has done.
    pub(crate) fn stats(&self) -> QueryCacheStats {
        let cache = self.lock();
        QueryCacheStats { columns: cache.columns.len(), scored: cache.scored }
    }

    /// Bytes held by the cached columns.
    pub(crate) fn bytes(&self) -> usize {
        self.lock()
            .columns
            .iter()
            .map(|c| (c.scores.capacity() + c.embedding.capacity()) * std::mem::size_of::<f32>())
            .sum()
    }
}

/// The channel count of the fused AVX-512 query path (LSeg's C).
const FUSED_DIM: usize = 512;
/// What a SIMD level brings to the C = 512 scoring walk ([`ScoreWalk`]).
#[cfg(target_arch = "x86_64")]
trait ScoreLevel: Simd {
    /// Cells widened and scored per group.
    const GROUP: usize;
    /// How many groups ahead rows are prefetched (0: none, the hardware prefetcher alone).
    const PREFETCH_GROUPS: usize;
    /// One row of f16 bits to f32.
    fn widen_row(self, src: &[u16], dst: &mut [f32]);
    /// The scores of a tile of widened rows.
    fn score_tile(self, tile: ScoreTile<'_>);
    /// Asks for the cache line holding `line`'s first value (a hint; it reads nothing).
    fn prefetch(self, line: &[u16]);
}

#[cfg(target_arch = "x86_64")]
impl ScoreLevel for pulp::x86::V4 {
    const GROUP: usize = KERNEL_CELLS;
    // Two groups ahead, so that reading the features from memory overlaps with the arithmetic.
    const PREFETCH_GROUPS: usize = 2;
    #[inline(always)]
    fn widen_row(self, src: &[u16], dst: &mut [f32]) {
        pulp::NullaryFnOnce::call(WidenV4 { simd: self, src, dst });
    }
    #[inline(always)]
    fn score_tile(self, tile: ScoreTile<'_>) {
        tile.score_fixed::<Self, FUSED_DIM, KERNEL_CELLS, FIXED_LABELS, 1>(self);
    }
    #[inline(always)]
    fn prefetch(self, line: &[u16]) {
        self.sse._mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(line.as_ptr().cast::<i8>());
    }
}

#[cfg(target_arch = "x86_64")]
impl ScoreLevel for pulp::x86::V3 {
    const GROUP: usize = V3_GROUP;
    // The rows are read in order: the hardware prefetcher alone did 5% better.
    const PREFETCH_GROUPS: usize = 0;
    #[inline(always)]
    fn widen_row(self, src: &[u16], dst: &mut [f32]) {
        pulp::NullaryFnOnce::call(WidenFiniteV3 { simd: self, src, dst });
    }
    #[inline(always)]
    fn score_tile(self, tile: ScoreTile<'_>) {
        tile.score_fixed::<Self, FUSED_DIM, V3_CELLS, V3_LABELS, 2>(self);
    }
    #[inline(always)]
    fn prefetch(self, line: &[u16]) {
        self.sse._mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(line.as_ptr().cast::<i8>());
    }
}

/// Scoring at C = 512 on a SIMD level: for each group of `S::GROUP` slots, widen their f16
/// features into an L1-resident buffer, score them, hand the scores on (and prefetch the rows
/// `S::PREFETCH_GROUPS` groups ahead).
#[cfg(target_arch = "x86_64")]
struct ScoreWalk<'a, 'b, S> {
    simd: S,
    arena: &'a FeatureArena,
    slots: Slots<'a>,
    text: &'a [f32],
    labels: usize,
    sink: &'b mut dyn FnMut(u32, &[f32]),
}

#[cfg(target_arch = "x86_64")]
impl<S: ScoreLevel> pulp::NullaryFnOnce for ScoreWalk<'_, '_, S> {
    type Output = ();

    #[inline(always)]
    fn call(self) {
        const D: usize = FUSED_DIM;
        let Self { simd, arena, slots, text, labels, sink } = self;
        let group = S::GROUP;
        let mut wide = vec![0.0f32; group * D];
        let mut scores = vec![0.0f32; group * labels];
        let n = slots.len();
        let mut start = 0;
        while start < n {
            let rows = (n - start).min(group);
            if S::PREFETCH_GROUPS > 0 {
                let ahead = start + S::PREFETCH_GROUPS * group;
                for slot in ahead..(ahead + group).min(n) {
                    let bits: &[u16] = arena.row(slots.get(slot)).reinterpret_cast();
                    // One prefetch per 64-byte line (32 f16 values); a hint, it reads nothing.
                    for line in bits.chunks(32) {
                        simd.prefetch(line);
                    }
                }
            }
            for (r, dst) in wide.chunks_exact_mut(D).take(rows).enumerate() {
                simd.widen_row(arena.row(slots.get(start + r)).reinterpret_cast(), dst);
            }
            simd.score_tile(ScoreTile {
                feats: &wide[..rows * D],
                text,
                labels,
                scores: &mut scores[..rows * labels],
            });
            for (r, row) in scores.chunks_exact(labels).take(rows).enumerate() {
                sink(slots.get(start + r), row);
            }
            start += rows;
        }
    }
}

/// f16 to f32: with AVX-512 when the CPU has it (16 values an instruction), otherwise through
/// `half` (F16C when the CPU has it, detected at run time). Exact either way.
fn widen(src: &[half::f16], dst: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if let Some(simd) = pulp::x86::V4::try_new() {
        simd.vectorize(WidenV4 { simd, src: src.reinterpret_cast(), dst });
        return;
    }
    src.convert_to_f32_slice(dst);
}

/// [`widen`] on AVX-512 (`vcvtph2ps` on 16 lanes).
#[cfg(target_arch = "x86_64")]
struct WidenV4<'a> {
    simd: pulp::x86::V4,
    src: &'a [u16],
    dst: &'a mut [f32],
}

#[cfg(target_arch = "x86_64")]
impl pulp::NullaryFnOnce for WidenV4<'_> {
    type Output = ();

    #[inline(always)]
    fn call(self) {
        use std::arch::x86_64::{__m256i, __m512};
        let (src16, src_tail) = pulp::as_arrays::<16, u16>(self.src);
        let (dst16, dst_tail) = pulp::as_arrays_mut::<16, f32>(self.dst);
        for (s, d) in src16.iter().zip(dst16) {
            let bits: __m256i = pulp::cast(*s);
            let wide: __m512 = self.simd.avx512f._mm512_cvtph_ps(bits);
            *d = pulp::cast(wide);
        }
        for (s, d) in src_tail.iter().zip(dst_tail) {
            *d = half::f16::from_bits(*s).to_f32();
        }
    }
}

/// [`WidenV3`] in fewer operations for rows without infinities or NaNs (the map's features are
/// finite means; a row that has one is widened by [`WidenV3`] instead): the f16 bits placed in
/// the high half, shifted right by 3 with the sign kept, the spread sign bits cleared, times
/// 2^112 (exact, subnormals included: the f32 product is the f16 value).
#[cfg(target_arch = "x86_64")]
struct WidenFiniteV3<'a> {
    simd: pulp::x86::V3,
    src: &'a [u16],
    dst: &'a mut [f32],
}

#[cfg(target_arch = "x86_64")]
impl pulp::NullaryFnOnce for WidenFiniteV3<'_> {
    type Output = ();

    #[inline(always)]
    fn call(self) {
        use std::arch::x86_64::{__m128i, __m256, __m256i};
        let Self { simd, src, dst } = self;
        let (i, f) = (simd.avx2, simd.avx);
        let splat = |v: u32| -> __m256i { pulp::cast([v; 8]) };
        let (keep, exp_mask) = (splat(0x8fff_ffff), splat(0x7c00));
        let scale: __m256 = pulp::cast([2.0f32.powi(112); 8]);
        let mut specials = splat(0);
        let (src8, src_tail) = pulp::as_arrays::<8, u16>(src);
        let (dst8, dst_tail) = pulp::as_arrays_mut::<8, f32>(&mut *dst);
        for (s, d) in src8.iter().zip(dst8) {
            let h: __m128i = pulp::cast(*s);
            let x = i._mm256_cvtepu16_epi32(h);
            let moved = i._mm256_and_si256(i._mm256_srai_epi32::<3>(i._mm256_slli_epi32::<16>(x)), keep);
            *d = pulp::cast(f._mm256_mul_ps(pulp::cast(moved), scale));
            let exp = i._mm256_and_si256(x, exp_mask);
            specials = i._mm256_or_si256(specials, i._mm256_cmpeq_epi32(exp, exp_mask));
        }
        let tail_special = src_tail.iter().any(|&b| b & 0x7c00 == 0x7c00);
        for (s, d) in src_tail.iter().zip(dst_tail) {
            *d = half::f16::from_bits(*s).to_f32();
        }
        let flags: [u32; 8] = pulp::cast(specials);
        if tail_special || flags.iter().any(|&v| v != 0) {
            WidenV3 { simd, src, dst }.call();
        }
    }
}

/// f16 to f32 on AVX2 without F16C (which pulp's x86-64-v3 level does not include): move the
/// exponent and mantissa into place and re-bias the exponent; infinities and NaNs take the f32
/// maximum exponent, and zeros and subnormals are made exact by a subtraction of 2^-14. The
/// same values as `half`'s conversion (NaNs stay NaN).
#[cfg(target_arch = "x86_64")]
struct WidenV3<'a> {
    simd: pulp::x86::V3,
    src: &'a [u16],
    dst: &'a mut [f32],
}

#[cfg(target_arch = "x86_64")]
impl pulp::NullaryFnOnce for WidenV3<'_> {
    type Output = ();

    #[inline(always)]
    fn call(self) {
        use std::arch::x86_64::{__m128i, __m256, __m256i};
        let Self { simd, src, dst } = self;
        let (i, f) = (simd.avx2, simd.avx);
        let splat = |v: i32| -> __m256i { pulp::cast([v; 8]) };
        let (sign_bit, magnitude, exp_mask) = (splat(0x8000), splat(0x7fff), splat(0x7c00 << 13));
        let rebias = splat(112 << 23);
        let (one_exp, two_m14) = (splat(1 << 23), splat(113 << 23));
        let zero = splat(0);
        let (src8, src_tail) = pulp::as_arrays::<8, u16>(src);
        let (dst8, dst_tail) = pulp::as_arrays_mut::<8, f32>(dst);
        for (s, d) in src8.iter().zip(dst8) {
            let h: __m128i = pulp::cast(*s);
            let x = i._mm256_cvtepu16_epi32(h);
            let sign = i._mm256_slli_epi32::<16>(i._mm256_and_si256(x, sign_bit));
            let em = i._mm256_slli_epi32::<13>(i._mm256_and_si256(x, magnitude));
            let exp = i._mm256_and_si256(em, exp_mask);
            let normal = i._mm256_add_epi32(em, rebias);
            let special = i._mm256_cmpeq_epi32(exp, exp_mask);
            let adjusted = i._mm256_add_epi32(normal, i._mm256_and_si256(special, rebias));
            let small = i._mm256_cmpeq_epi32(exp, zero);
            let denormal: __m256 =
                f._mm256_sub_ps(pulp::cast(i._mm256_add_epi32(adjusted, one_exp)), pulp::cast(two_m14));
            let value = f._mm256_blendv_ps(pulp::cast(adjusted), denormal, pulp::cast(small));
            let out: __m256i = i._mm256_or_si256(pulp::cast(value), sign);
            *d = pulp::cast(out);
        }
        for (s, d) in src_tail.iter().zip(dst_tail) {
            *d = half::f16::from_bits(*s).to_f32();
        }
    }
}

/// Scores of a tile of cells against every label: `scores[r * labels + l]` = dot(cell r, label l).
struct ScoreTile<'a> {
    /// `rows x dim` f32 features.
    feats: &'a [f32],
    /// `labels x dim` embeddings.
    text: &'a [f32],
    labels: usize,
    /// `rows x labels` out.
    scores: &'a mut [f32],
}

impl ScoreTile<'_> {
    /// The tile for a channel count `D` known at compile time (a multiple of `P` x the lane
    /// count), in register blocks of `R` cells x `L` labels, each dot product summed in `P`
    /// accumulators (see [`dot_fixed`]).
    #[inline(always)]
    fn score_fixed<S: Simd, const D: usize, const R: usize, const L: usize, const P: usize>(self, simd: S) {
        let Self { feats, text, labels, scores } = self;
        let rows = feats.len() / D;
        let mut r = 0;
        while r < rows {
            let n = if rows - r >= R { R } else { 1 };
            let cells = &feats[r * D..(r + n) * D];
            let mut l = 0;
            while l < labels {
                let m = if labels - l >= L { L } else { 1 };
                let text_block = &text[l * D..(l + m) * D];
                if n == R && m == L {
                    let out = dot_fixed::<S, R, L, P, D>(simd, cells, text_block);
                    for (i, row) in out.iter().enumerate() {
                        scores[(r + i) * labels + l..(r + i) * labels + l + L].copy_from_slice(row);
                    }
                } else if n == R {
                    let out = dot_fixed::<S, R, 1, P, D>(simd, cells, text_block);
                    for (i, row) in out.iter().enumerate() {
                        scores[(r + i) * labels + l] = row[0];
                    }
                } else if m == L {
                    let out = dot_fixed::<S, 1, L, P, D>(simd, cells, text_block);
                    scores[r * labels + l..r * labels + l + L].copy_from_slice(&out[0]);
                } else {
                    scores[r * labels + l] = dot_fixed::<S, 1, 1, P, D>(simd, cells, text_block)[0][0];
                }
                l += m;
            }
            r += n;
        }
    }
}

/// R cells (`R x D`, row-major) against L labels (`L x D`): R x L x P accumulators in registers.
///
/// The order of the sums is the same on every SIMD width, so the AVX2 and AVX-512 paths give the
/// same bits: channel `c` goes into partial sum `c mod 16` by fused multiply-add, in channel
/// order; then the 16 partials fold in halves (`p[j] + p[j + 8]`, then `+4`, `+2`, `+1`), as
/// pulp's AVX-512 `reduce_sum_f32s` does. AVX-512 holds the 16 partials in one register (`P =
/// 1`); AVX2 in two (`P = 2`, lanes 0-7 and 8-15), added before the 8-lane fold.
#[inline(always)]
fn dot_fixed<S: Simd, const R: usize, const L: usize, const P: usize, const D: usize>(
    simd: S,
    cells: &[f32],
    text: &[f32],
) -> [[f32; L]; R] {
    let steps = D / S::F32_LANES;
    let a = S::as_simd_f32s(&cells[..R * D]).0;
    let b = S::as_simd_f32s(&text[..L * D]).0;
    let (a, b) = (&a[..R * steps], &b[..L * steps]);
    let mut acc = [[[simd.splat_f32s(0.0); P]; L]; R];
    let mut k = 0;
    while k < steps {
        for q in 0..P {
            let bk: [S::f32s; L] = std::array::from_fn(|j| b[j * steps + k + q]);
            for (i, acc_row) in acc.iter_mut().enumerate() {
                let ak = a[i * steps + k + q];
                for (c, &bkj) in acc_row.iter_mut().zip(&bk) {
                    c[q] = simd.mul_add_e_f32s(ak, bkj, c[q]);
                }
            }
        }
        k += P;
    }
    // Loops, not array::map: closures are not compiled with the SIMD target features.
    let mut out = [[0.0f32; L]; R];
    for (out_row, acc_row) in out.iter_mut().zip(&acc) {
        for (o, partials) in out_row.iter_mut().zip(acc_row) {
            let mut v = partials[0];
            for &p in &partials[1..] {
                v = simd.add_f32s(v, p);
            }
            *o = simd.reduce_sum_f32s(v);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::test_values::values;

    /// The C = 512 kernel, compiled for AVX-512 (when this CPU has it) and without SIMD (so CI
    /// machines without AVX-512 still check its indexing), gives the f64 dot products to f32
    /// rounding, with cell and label counts on and off its register blocks.
    #[test]
    fn every_simd_path_scores_like_f64() {
        for (dim, rows, labels) in [(512usize, 11usize, 20usize), (512, 4, 7), (512, 3, 1)] {
            let feats = values(rows * dim, 1);
            let text = values(labels * dim, 2);
            let want: Vec<f64> = (0..rows * labels)
                .map(|i| {
                    let (r, l) = (i / labels, i % labels);
                    (0..dim).map(|c| f64::from(feats[r * dim + c]) * f64::from(text[l * dim + c])).sum()
                })
                .collect();
            let check = |got: &[f32], path: &str| {
                for (g, w) in got.iter().zip(&want) {
                    assert!((f64::from(*g) - w).abs() < 1e-4, "{path} C={dim}: {g} vs {w}");
                }
            };
            fn tile<'a>(
                feats: &'a [f32],
                text: &'a [f32],
                dim: usize,
                scores: &'a mut [f32],
            ) -> ScoreTile<'a> {
                let labels = text.len() / dim;
                ScoreTile { feats, text, labels, scores }
            }
            let mut scores = vec![0.0f32; rows * labels];
            tile(&feats, &text, dim, &mut scores).score_fixed::<_, 512, 4, 5, 1>(pulp::Scalar::new());
            check(&scores, "scalar");
            // The SIMD paths sum in one fixed order (see `dot_fixed`): the same bits as this
            // scalar rendering of it, so the same bits as each other.
            let canonical: Vec<u32> = (0..rows * labels)
                .map(|i| {
                    let (r, l) = (i / labels, i % labels);
                    let mut p = [0.0f32; 16];
                    for c in 0..dim {
                        p[c % 16] = feats[r * dim + c].mul_add(text[l * dim + c], p[c % 16]);
                    }
                    let mut width = 8;
                    while width > 0 {
                        for j in 0..width {
                            p[j] += p[j + width];
                        }
                        width /= 2;
                    }
                    p[0].to_bits()
                })
                .collect();
            #[cfg(target_arch = "x86_64")]
            {
                let bits = |s: &[f32]| s.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
                if let Some(simd) = pulp::x86::V4::try_new() {
                    let mut scores = vec![0.0f32; rows * labels];
                    simd.vectorize(FixedV4 { simd, tile: tile(&feats, &text, dim, &mut scores) });
                    check(&scores, "avx512");
                    assert_eq!(bits(&scores), canonical, "avx512 {rows}x{labels}");
                }
                if let Some(simd) = pulp::x86::V3::try_new() {
                    let mut scores = vec![0.0f32; rows * labels];
                    simd.vectorize(FixedV3 { simd, tile: tile(&feats, &text, dim, &mut scores) });
                    check(&scores, "avx2");
                    assert_eq!(bits(&scores), canonical, "avx2 {rows}x{labels}");
                }
            }
        }
    }

    /// A map's query through each SIMD level's whole walk (widening, groups, tails): the AVX2 and
    /// AVX-512 paths give the canonical order's bits, the portable one the same scores to
    /// rounding; cells off the groups' sizes, an f16 subnormal and a negative zero in the rows.
    #[test]
    fn every_level_scores_a_map_like_the_canonical_order() {
        let dim = 512;
        let (cells, labels) = (1031usize, 20usize);
        let mut map = VlMap::new(crate::MapperConfig { feature_dim: dim, ..Default::default() }).unwrap();
        for i in 0..cells {
            let mut f = values(dim, 100 + i as u32);
            f[3] = 3.0e-6; // an f16 subnormal
            f[5] = -0.0;
            map.set_feature(Cell { col: (i % 40) as i32, row: (i / 40) as i32 }, &f, 1).unwrap();
        }
        let text = values(labels * dim, 7);
        let canonical = |slot: usize, l: usize| -> f32 {
            let mut wide = vec![0.0f32; dim];
            map.arena.row(slot as u32).convert_to_f32_slice(&mut wide);
            let mut p = [0.0f32; 16];
            for c in 0..dim {
                p[c % 16] = wide[c].mul_add(text[l * dim + c], p[c % 16]);
            }
            let mut width = 8;
            while width > 0 {
                for j in 0..width {
                    p[j] += p[j + width];
                }
                width /= 2;
            }
            p[0]
        };
        for level in SimdLevel::available() {
            let mut got = vec![f32::NAN; cells * labels];
            map.score_slots_on(level, Slots::All(cells), &text, labels, &mut |slot, row| {
                got[slot as usize * labels..(slot as usize + 1) * labels].copy_from_slice(row);
            })
            .unwrap();
            for (i, &g) in got.iter().enumerate() {
                let want = canonical(i / labels, i % labels);
                if level == SimdLevel::Portable {
                    assert!((g - want).abs() < 1e-4, "{level:?} {i}: {g} vs {want}");
                } else {
                    assert_eq!(
                        g.to_bits(),
                        want.to_bits(),
                        "{level:?} slot {} label {}",
                        i / labels,
                        i % labels
                    );
                }
            }
        }
    }

    /// The kernel under AVX2 target features.
    #[cfg(target_arch = "x86_64")]
    struct FixedV3<'a> {
        simd: pulp::x86::V3,
        tile: ScoreTile<'a>,
    }

    #[cfg(target_arch = "x86_64")]
    impl pulp::NullaryFnOnce for FixedV3<'_> {
        type Output = ();
        #[inline(always)]
        fn call(self) {
            self.tile.score_fixed::<pulp::x86::V3, 512, V3_CELLS, V3_LABELS, 2>(self.simd);
        }
    }

    /// The AVX2 widening gives `half`'s conversion for every f16 (NaNs stay NaN).
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx2_widening_is_exact_for_every_half() {
        let Some(simd) = pulp::x86::V3::try_new() else {
            return;
        };
        let bits: Vec<u16> = (0..=u16::MAX).chain([0x3c00, 0x8001, 0x7e00]).collect();
        let mut got = vec![0.0f32; bits.len()];
        simd.vectorize(WidenV3 { simd, src: &bits, dst: &mut got });
        for (&b, g) in bits.iter().zip(&got) {
            let want = half::f16::from_bits(b).to_f32();
            assert!(
                want.to_bits() == g.to_bits() || (want.is_nan() && g.is_nan()),
                "{b:#06x}: {g} vs {want}"
            );
        }
    }

    /// The kernel under AVX-512 target features.
    #[cfg(target_arch = "x86_64")]
    struct FixedV4<'a> {
        simd: pulp::x86::V4,
        tile: ScoreTile<'a>,
    }

    #[cfg(target_arch = "x86_64")]
    impl pulp::NullaryFnOnce for FixedV4<'_> {
        type Output = ();
        #[inline(always)]
        fn call(self) {
            self.tile.score_fixed::<pulp::x86::V4, 512, KERNEL_CELLS, FIXED_LABELS, 1>(self.simd);
        }
    }

    /// The AVX-512 widening gives `half`'s exact conversion, specials included.
    #[test]
    fn widening_is_exact() {
        let mut bits: Vec<u16> = (0..=u16::MAX).step_by(7).collect();
        bits.extend([0x0000, 0x8000, 0x7c00, 0xfc00, 0x0001, 0x03ff, 0x7bff]);
        let halves: Vec<half::f16> = bits.iter().map(|&b| half::f16::from_bits(b)).collect();
        let mut got = vec![0.0f32; halves.len()];
        widen(&halves, &mut got);
        for (h, g) in halves.iter().zip(&got) {
            let want = h.to_f32();
            assert!(want.to_bits() == g.to_bits() || (want.is_nan() && g.is_nan()), "{h:?}: {g} vs {want}");
        }
    }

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
