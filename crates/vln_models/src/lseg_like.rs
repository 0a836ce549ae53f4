//! An LSeg-like semantics stand-in for the simulator: the object-id image turned into per-pixel
//! features that make grounding about as hard as LSeg makes it, instead of the exact label embeddings
//! of [`GroundTruthSemanticEncoder`](crate::GroundTruthSemanticEncoder) (a map query there is a string
//! match at cosine 1).
//!
//! Per frame: the ids are counted over coarse blocks (LSeg's ViT-L/16 patches); ids covering too little
//! of a block, or too few blocks of the frame, are dropped (LSeg loses small and far objects); each kept
//! object is embedded as its noun plus a weaker attribute, sometimes partly as a confusable class
//! chosen by text similarity; the block features are the area-weighted mean of their objects' plus
//! seeded noise; they are bilinearly upsampled to the output size (labels bleed across boundaries)
//! and L2-normalised per pixel. docs/semantics.md describes every parameter and what is not modelled.

use std::collections::BTreeMap;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::text::{l2_normalise, TextEncoder};
use crate::visual::{CameraFrame, FeatureImage, VisualEncoder};
use crate::ModelError;

/// The 40 Matterport3D categories (mpcat40), the label list VLMaps queries with.
pub use vln_core::MATTERPORT_40 as MPCAT40;

/// Config of the LSeg-like semantics stand-in (docs/semantics.md gives each value's source).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LsegLikeConfig {
    /// Output columns; 160 x 120 as the ground-truth encoder (the mapper samples it per depth pixel).
    pub output_width: u32,
    /// Output rows.
    pub output_height: u32,
    /// Side of the coarse blocks, in object-id (camera) pixels: LSeg's ViT-L/16 sees 16 px patches
    /// (its DPT head refines to H/2 and upsamples by 2, but the semantics come from the patches).
    pub block_px: u32,
    /// Weight of the label's attribute words (all but the last) against its noun (the last word):
    /// LSeg's pixels match the class far better than the colour or material.
    pub attribute_weight: f32,
    /// Norm of the per-block, per-frame Gaussian noise added to the unit object embeddings (each of
    /// the C components has standard deviation `noise_std / sqrt(C)`); the map's running mean must
    /// average it out.
    pub noise_std: f32,
    /// Probability, per object and frame, that the object is embedded partly as a confusable class.
    pub confusion_prob: f32,
    /// Share of the confusable class in a confused object's embedding (0: none, 1: all).
    pub confusion_mix: f32,
    /// The classes an object can be confused with: the nouns (last words) of these labels.
    pub confusion_vocabulary: Vec<String>,
    /// A vocabulary noun is confusable with an object's noun when their text-embedding cosine exceeds
    /// this (tuned for the lexical test encoder, whose unrelated nouns sit at 0.65-0.78; retune for
    /// another text encoder).
    pub confusion_min_cosine: f32,
    /// At most this many confusable classes per object (the most similar), one drawn per confusion.
    pub confusion_candidates: usize,
    /// An object covering less than this fraction of a block is dropped from that block (its share
    /// goes to the block's other ids).
    pub min_object_fraction: f32,
    /// An object kept in fewer than this many blocks of a frame is dropped from the frame.
    pub min_object_blocks: u32,
    /// The label of ids missing from the table, and of blocks whose every id was dropped.
    pub unknown_label: String,
    /// Seed of the noise and the confusions (with a frame counter: deterministic for a seed).
    pub seed: u64,
}

impl Default for LsegLikeConfig {
    fn default() -> Self {
        Self {
            output_width: 160,
            output_height: 120,
            block_px: 16,
            attribute_weight: 0.3,
            noise_std: 0.5,
            confusion_prob: 0.2,
            confusion_mix: 0.5,
            confusion_vocabulary: MPCAT40.iter().map(|s| (*s).to_string()).collect(),
            confusion_min_cosine: 0.8,
            confusion_candidates: 3,
            min_object_fraction: 0.2,
            min_object_blocks: 2,
            unknown_label: "other".to_string(),
            seed: 0,
        }
    }
}

impl LsegLikeConfig {
    fn validate(&self) -> Result<(), ModelError> {
        let unit = |name: &str, v: f32| {
            if (0.0..=1.0).contains(&v) {
                Ok(())
            } else {
                Err(ModelError::Config(format!("lseg_like {name} = {v}: must be in 0..=1")))
            }
        };
        if self.output_width == 0 || self.output_height == 0 || self.block_px == 0 {
            return Err(ModelError::Config("lseg_like output size and block_px must be positive".into()));
        }
        if !self.attribute_weight.is_finite() || self.attribute_weight < 0.0 {
            return Err(ModelError::Config(format!(
                "lseg_like attribute_weight = {}: must be >= 0",
                self.attribute_weight
            )));
        }
        if !self.noise_std.is_finite() || self.noise_std < 0.0 {
            return Err(ModelError::Config(format!(
                "lseg_like noise_std = {}: must be >= 0",
                self.noise_std
            )));
        }
        unit("confusion_prob", self.confusion_prob)?;
        unit("confusion_mix", self.confusion_mix)?;
        unit("min_object_fraction", self.min_object_fraction)?;
        if !(-1.0..=1.0).contains(&self.confusion_min_cosine) {
            return Err(ModelError::Config(format!(
                "lseg_like confusion_min_cosine = {}: must be in -1..=1",
                self.confusion_min_cosine
            )));
        }
        Ok(())
    }
}

/// One labelled id: its clean embedding and the classes it may be confused with.
#[derive(Debug, Clone)]
struct Class {
    /// Unit vector: noun + attribute_weight * attributes.
    embedding: Vec<f32>,
    /// The confusable nouns, most similar first: (noun, cosine with the object's noun, unit embedding).
    confusables: Vec<(String, f32, Vec<f32>)>,
}

/// The LSeg-like semantics stand-in (simulator only; needs the object-id image).
#[derive(Debug, Clone)]
pub struct LsegLikeSemanticEncoder {
    config: LsegLikeConfig,
    dim: usize,
    by_id: BTreeMap<u32, Class>,
    unknown: Vec<f32>,
    frame: u64,
}

/// The last word of a label is its noun, the words before are its attributes ("green chair").
fn split_label(label: &str) -> (String, Option<String>) {
    let words: Vec<&str> = label.split_whitespace().collect();
    match words.split_last() {
        Some((noun, [])) => ((*noun).to_string(), None),
        Some((noun, attributes)) => ((*noun).to_string(), Some(attributes.join(" "))),
        None => (String::new(), None),
    }
}

fn dot(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// SplitMix64: decorrelates (seed, frame, id) into one generator seed.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl LsegLikeSemanticEncoder {
    /// Embeds the labels of `labels_by_id` (the caller gives floor and walls as "floor" and "wall"),
    /// the unknown label and the confusion vocabulary once with `text`, and picks each label's
    /// confusable classes by text similarity.
    pub fn new(
        config: LsegLikeConfig,
        labels_by_id: &BTreeMap<u32, String>,
        text: &mut dyn TextEncoder,
    ) -> Result<Self, ModelError> {
        config.validate()?;
        let dim = text.dim();
        let embed = |text: &mut dyn TextEncoder, texts: &[&str]| -> Result<Vec<Vec<f32>>, ModelError> {
            let e = text.encode(texts)?;
            (0..texts.len())
                .map(|i| {
                    e.row(i).map(<[f32]>::to_vec).ok_or_else(|| {
                        ModelError::InvalidInput(format!("text encoder returned {} embeddings", e.len()))
                    })
                })
                .collect()
        };
        // the vocabulary's nouns, each once
        let mut vocabulary: Vec<String> = Vec::new();
        for label in &config.confusion_vocabulary {
            let (noun, _) = split_label(label);
            if !noun.is_empty() && !vocabulary.contains(&noun) {
                vocabulary.push(noun);
            }
        }
        let vocabulary_refs: Vec<&str> = vocabulary.iter().map(String::as_str).collect();
        let vocabulary_embeddings = embed(text, &vocabulary_refs)?;
        let mut by_id = BTreeMap::new();
        for (id, label) in labels_by_id {
            let (noun, attributes) = split_label(label);
            if noun.is_empty() {
                return Err(ModelError::Config(format!("object id {id} has an empty label")));
            }
            let noun_embedding = embed(text, &[noun.as_str()])?.remove(0);
            let mut embedding = noun_embedding.clone();
            if let Some(attributes) = &attributes {
                let a = embed(text, &[attributes.as_str()])?.remove(0);
                embedding.iter_mut().zip(&a).for_each(|(e, a)| *e += config.attribute_weight * a);
            }
            l2_normalise(&mut embedding);
            // confusable: the most similar other nouns of the vocabulary, by the same text encoder
            let mut scored: Vec<(f32, usize)> = vocabulary
                .iter()
                .enumerate()
                .filter(|(_, v)| **v != noun)
                .map(|(i, _)| (dot(&noun_embedding, &vocabulary_embeddings[i]), i))
                .filter(|(c, _)| *c > config.confusion_min_cosine)
                .collect();
            scored.sort_by(|a, b| b.0.total_cmp(&a.0));
            scored.truncate(config.confusion_candidates);
            tracing::debug!(
                label = %label,
                confusables = ?scored.iter().map(|(c, i)| format!("{} {c:.3}", vocabulary[*i])).collect::<Vec<_>>(),
                "lseg_like classes"
            );
            let confusables = scored
                .iter()
                .map(|(c, i)| (vocabulary[*i].clone(), *c, vocabulary_embeddings[*i].clone()))
                .collect();
            by_id.insert(*id, Class { embedding, confusables });
        }
        let mut unknown = embed(text, &[config.unknown_label.as_str()])?.remove(0);
        l2_normalise(&mut unknown);
        Ok(Self { config, dim, by_id, unknown, frame: 0 })
    }

    /// The nouns an id may be confused with and their text cosine with its noun, most similar first.
    pub fn confusables(&self, id: u32) -> Option<Vec<(&str, f32)>> {
        self.by_id.get(&id).map(|c| c.confusables.iter().map(|(n, cos, _)| (n.as_str(), *cos)).collect())
    }

    /// This frame's embedding of a kept id: its class (sometimes partly a confusable one) or unknown.
    fn frame_embedding(&self, id: u32) -> Vec<f32> {
        let Some(class) = self.by_id.get(&id) else {
            return self.unknown.clone();
        };
        // one generator per (seed, frame, id): an object's draws do not depend on the others in view
        let mut rng =
            ChaCha8Rng::seed_from_u64(mix(self.config.seed ^ mix(self.frame) ^ mix(u64::from(id) << 32)));
        if class.confusables.is_empty() || rng.gen::<f32>() >= self.config.confusion_prob {
            return class.embedding.clone();
        }
        let (_, _, other) = &class.confusables[rng.gen_range(0..class.confusables.len())];
        let m = self.config.confusion_mix;
        let mut e: Vec<f32> = class.embedding.iter().zip(other).map(|(a, b)| (1.0 - m) * a + m * b).collect();
        l2_normalise(&mut e);
        e
    }
}

impl VisualEncoder for LsegLikeSemanticEncoder {
    fn feature_dim(&self) -> usize {
        self.dim
    }

    fn encode(&mut self, frame: &CameraFrame<'_>) -> Result<FeatureImage, ModelError> {
        let (ids, src_w, src_h) = crate::visual::object_ids(frame, "lseg_like")?;
        let block = self.config.block_px as usize;
        let (bw, bh) = (src_w.div_ceil(block), src_h.div_ceil(block));
        // pixel counts per id in each block
        let mut counts: Vec<Vec<(u32, u32)>> = vec![Vec::new(); bw * bh];
        for y in 0..src_h {
            let row = &ids[y * src_w..(y + 1) * src_w];
            for (x, &id) in row.iter().enumerate() {
                let cell = &mut counts[(y / block) * bw + x / block];
                match cell.iter_mut().find(|(i, _)| *i == id) {
                    Some((_, n)) => *n += 1,
                    None => cell.push((id, 1)),
                }
            }
        }
        // drop ids under min_object_fraction of a block, then ids kept in too few blocks
        let mut blocks_of: BTreeMap<u32, u32> = BTreeMap::new();
        for (b, cell) in counts.iter_mut().enumerate() {
            let (bx, by) = (b % bw, b / bw);
            let area = ((src_w - bx * block).min(block) * (src_h - by * block).min(block)) as f32;
            cell.retain(|(_, n)| *n as f32 >= self.config.min_object_fraction * area);
            for (id, _) in cell.iter() {
                *blocks_of.entry(*id).or_insert(0) += 1;
            }
        }
        blocks_of.retain(|_, n| *n >= self.config.min_object_blocks);
        let embeddings: BTreeMap<u32, Vec<f32>> =
            blocks_of.keys().map(|&id| (id, self.frame_embedding(id))).collect();
        // block features: area-weighted mean of the kept ids, plus noise
        let c = self.dim;
        let mut noise_rng = ChaCha8Rng::seed_from_u64(mix(self.config.seed ^ mix(self.frame)));
        let sigma = self.config.noise_std / (c as f32).sqrt();
        let mut grid = vec![0.0f32; bw * bh * c];
        for (b, cell) in counts.iter().enumerate() {
            let out = &mut grid[b * c..(b + 1) * c];
            let kept: Vec<(&Vec<f32>, u32)> =
                cell.iter().filter_map(|(id, n)| embeddings.get(id).map(|e| (e, *n))).collect();
            let total: u32 = kept.iter().map(|(_, n)| n).sum();
            if total == 0 {
                out.copy_from_slice(&self.unknown);
            } else {
                for (e, n) in kept {
                    let w = n as f32 / total as f32;
                    out.iter_mut().zip(e).for_each(|(o, v)| *o += w * v);
                }
            }
            // drawn for every block whatever it holds, so the noise of a block depends only on the frame
            for o in out.iter_mut() {
                let z: f32 = noise_rng.sample(StandardNormal);
                *o += sigma * z;
            }
        }
        // bilinear upsampling between block centres, then unit length per pixel
        let (w, h) = (self.config.output_width as usize, self.config.output_height as usize);
        let plane = w * h;
        let mut data = vec![0.0f32; c * plane];
        let axis = |o: usize, out_n: usize, src_n: usize, blocks: usize| {
            let source = (o as f32 + 0.5) * src_n as f32 / out_n as f32;
            let t = (source / block as f32 - 0.5).clamp(0.0, (blocks - 1) as f32);
            let i0 = t.floor() as usize;
            (i0, (i0 + 1).min(blocks - 1), t - i0 as f32)
        };
        let mut px = vec![0.0f32; c];
        for y in 0..h {
            let (y0, y1, ty) = axis(y, h, src_h, bh);
            for x in 0..w {
                let (x0, x1, tx) = axis(x, w, src_w, bw);
                let corners = [
                    (y0 * bw + x0, (1.0 - tx) * (1.0 - ty)),
                    (y0 * bw + x1, tx * (1.0 - ty)),
                    (y1 * bw + x0, (1.0 - tx) * ty),
                    (y1 * bw + x1, tx * ty),
                ];
                px.iter_mut().for_each(|v| *v = 0.0);
                for (b, weight) in corners {
                    if weight > 0.0 {
                        px.iter_mut().zip(&grid[b * c..(b + 1) * c]).for_each(|(p, g)| *p += weight * g);
                    }
                }
                l2_normalise(&mut px);
                let offset = y * w + x;
                for (channel, value) in px.iter().enumerate() {
                    data[channel * plane + offset] = *value;
                }
            }
        }
        self.frame += 1;
        FeatureImage::new(c, h, w, data)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::text::test_support::OneHot;

    fn quiet() -> LsegLikeConfig {
        LsegLikeConfig { noise_std: 0.0, confusion_prob: 0.0, ..Default::default() }
    }

    #[test]
    fn labels_split_into_noun_and_attributes() {
        assert_eq!(split_label("green chair"), ("chair".into(), Some("green".into())));
        assert_eq!(split_label("chest of drawers"), ("drawers".into(), Some("chest of".into())));
        assert_eq!(split_label(" box "), ("box".into(), None));
    }

    #[test]
    fn floor_wall_and_unknown_ids_get_their_words() {
        let labels = BTreeMap::from([(1u32, "floor".to_string()), (2, "wall".to_string())]);
        let mut text = OneHot(vec![], 64);
        let mut encoder = LsegLikeSemanticEncoder::new(quiet(), &labels, &mut text).unwrap();
        // 64 x 64: top half wall, bottom-left floor, bottom-right an unlabelled id
        let ids: Vec<u32> = (0..64 * 64)
            .map(|i| {
                if i / 64 < 32 {
                    2
                } else if i % 64 < 32 {
                    1
                } else {
                    0
                }
            })
            .collect();
        let rgb = vec![0u8; 64 * 64 * 3];
        let frame = CameraFrame { width: 64, height: 64, rgb: &rgb, object_ids: Some(&ids) };
        let f = encoder.encode(&frame).unwrap();
        let at = |word: &str, x: usize, y: usize| {
            let channel = text.0.iter().position(|l| l == word).unwrap();
            f.get(channel, y, x).unwrap()
        };
        let (w, h) = (f.w, f.h);
        assert!(at("wall", 0, 0) > 0.999);
        assert!(at("floor", 0, h - 1) > 0.999);
        assert!(at("other", w - 1, h - 1) > 0.999);
    }

    #[test]
    fn an_object_in_too_few_blocks_is_dropped() {
        let labels = BTreeMap::from([(1u32, "floor".to_string()), (7, "box".to_string())]);
        let mut text = OneHot(vec![], 64);
        let config = LsegLikeConfig { output_width: 64, output_height: 64, ..quiet() };
        let mut encoder = LsegLikeSemanticEncoder::new(config, &labels, &mut text).unwrap();
        // the box fills exactly one 16 px block: above min_object_fraction, under min_object_blocks (2)
        let ids: Vec<u32> = (0..64 * 64).map(|i| if i / 64 < 16 && i % 64 < 16 { 7 } else { 1 }).collect();
        let rgb = vec![0u8; 64 * 64 * 3];
        let frame = CameraFrame { width: 64, height: 64, rgb: &rgb, object_ids: Some(&ids) };
        let f = encoder.encode(&frame).unwrap();
        let channel = |word: &str| text.0.iter().position(|l| l == word).unwrap();
        // the block it filled holds nothing kept: unknown; the block beside it is floor
        assert_eq!(f.get(channel("box"), 0, 0), Some(0.0));
        assert!(f.get(channel("other"), 0, 0).unwrap() > 0.999);
        assert!(f.get(channel("floor"), 0, 24).unwrap() > 0.999);
    }

    #[test]
    fn bad_configs_and_frames_are_errors() {
        let mut text = OneHot(vec![], 64);
        let bad = LsegLikeConfig { confusion_prob: 1.5, ..Default::default() };
        assert!(matches!(
            LsegLikeSemanticEncoder::new(bad, &BTreeMap::new(), &mut text),
            Err(ModelError::Config(_))
        ));
        let bad = LsegLikeConfig { block_px: 0, ..Default::default() };
        assert!(LsegLikeSemanticEncoder::new(bad, &BTreeMap::new(), &mut text).is_err());
        let mut encoder =
            LsegLikeSemanticEncoder::new(LsegLikeConfig::default(), &BTreeMap::new(), &mut text).unwrap();
        let rgb = vec![0u8; 12];
        let frame = CameraFrame { width: 2, height: 2, rgb: &rgb, object_ids: None };
        assert!(matches!(encoder.encode(&frame), Err(ModelError::InvalidInput(_))));
        let ids = [1u32; 3];
        let frame = CameraFrame { width: 2, height: 2, rgb: &rgb, object_ids: Some(&ids) };
        assert!(matches!(encoder.encode(&frame), Err(ModelError::InvalidInput(_))));
    }

    #[test]
    fn config_reads_from_yaml_like_json_and_rejects_unknown_fields() {
        let c: LsegLikeConfig = serde_json::from_str(r#"{"seed": 3, "noise_std": 0.1}"#).unwrap();
        assert_eq!((c.seed, c.noise_std, c.block_px), (3, 0.1, 16));
        assert_eq!(c.confusion_vocabulary.len(), 40);
        assert!(serde_json::from_str::<LsegLikeConfig>(r#"{"nois_std": 0.1}"#).is_err());
    }
}
