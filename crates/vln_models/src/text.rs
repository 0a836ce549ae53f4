//! Text side: the CLIP BPE tokenizer (through the `tokenizers` crate, ids equal to open_clip's) and
//! the ONNX CLIP text tower behind the [`TextEncoder`] trait, with embeddings L2-normalised and
//! cached per label string (the localizer asks for the same labels at every step).
//!
//! The tokenizer is open_clip's `SimpleTokenizer` with its default `clean="lower"`, rebuilt from the
//! same vocabulary file (`models/clip/bpe_simple_vocab_16e6.txt.gz`, MIT, compiled into the crate):
//! NFC, whitespace runs collapsed to one space and trimmed, lower case; CLIP's split regex; the GPT-2
//! byte-to-unicode map without a prefix space; BPE with the end-of-word suffix `</w>`; start 49406,
//! end 49407, padded with 0 to 77 tokens; longer texts keep their first 75 tokens then the end token,
//! as open_clip truncates. Not reproduced: ftfy's mojibake repair and HTML-entity unescaping
//! (`&amp;` stays as typed), which no label or instruction of this project needs.

use std::collections::HashMap;
use std::io::Read;
use std::path::{Path, PathBuf};

use ort::session::Session;
use ort::value::TensorRef;
use serde::{Deserialize, Serialize};
use tokenizers::models::bpe::{Vocab, BPE};
use tokenizers::normalizers::{Lowercase, Replace, Sequence as NormalizerSequence, Strip, NFC};
use tokenizers::pre_tokenizers::byte_level::ByteLevel;
use tokenizers::pre_tokenizers::sequence::Sequence as PreTokenizerSequence;
use tokenizers::pre_tokenizers::split::{Split, SplitPattern};
use tokenizers::processors::template::TemplateProcessing;
use tokenizers::{
    PaddingDirection, PaddingParams, PaddingStrategy, SplitDelimiterBehavior, Tokenizer, TruncationDirection,
    TruncationParams, TruncationStrategy,
};

use crate::contract::{ModelContract, ModelKind, CONTEXT_LENGTH};
use crate::runtime::{open_session, RuntimeOptions};
use crate::ModelError;

/// `<start_of_text>`.
pub const START_OF_TEXT_ID: u32 = 49406;
/// `<end_of_text>`.
pub const END_OF_TEXT_ID: u32 = 49407;
/// Padding id (open_clip pads with 0, which is also the token "!"; the model masks by position).
pub const PAD_ID: u32 = 0;

/// The vocabulary file shipped in `models/clip/` (from the open_clip_torch wheel, MIT licence).
const BUNDLED_VOCAB_GZ: &[u8] =
    include_bytes!(concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/clip/bpe_simple_vocab_16e6.txt.gz"));

/// CLIP's pre-tokenisation pattern (open_clip `SimpleTokenizer.pat` without its special tokens).
const CLIP_SPLIT_PATTERN: &str = r"'s|'t|'re|'ve|'m|'ll|'d|[\p{L}]+|[\p{N}]|[^\s\p{L}\p{N}]+";

/// Number of BPE merges CLIP uses from the file (`49152 - 256 - 2`).
const NUM_MERGES: usize = 48_894;

/// The CLIP BPE tokenizer.
#[derive(Clone)]
pub struct ClipTokenizer {
    tokenizer: Tokenizer,
}

impl std::fmt::Debug for ClipTokenizer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ClipTokenizer").finish_non_exhaustive()
    }
}

impl ClipTokenizer {
    /// The tokenizer built from the vocabulary compiled into the crate.
    pub fn bundled() -> Result<Self, ModelError> {
        Self::from_vocab_gz(BUNDLED_VOCAB_GZ)
    }

    /// The tokenizer built from a `bpe_simple_vocab_16e6.txt.gz` file.
    pub fn from_vocab_file(path: &Path) -> Result<Self, ModelError> {
        let bytes =
            std::fs::read(path).map_err(|source| ModelError::Io { path: path.to_path_buf(), source })?;
        Self::from_vocab_gz(&bytes)
    }

    /// The tokenizer built from the gzipped merges file's bytes.
    pub fn from_vocab_gz(gz: &[u8]) -> Result<Self, ModelError> {
        let mut text = String::new();
        flate2::read::GzDecoder::new(gz)
            .read_to_string(&mut text)
            .map_err(|e| ModelError::Tokenizer(format!("reading the gzipped BPE vocabulary: {e}")))?;
        // Line 0 is a version header; CLIP uses the next NUM_MERGES lines.
        let merges: Vec<(String, String)> = text
            .lines()
            .skip(1)
            .take(NUM_MERGES)
            .map(|line| {
                let mut parts = line.split(' ');
                match (parts.next(), parts.next(), parts.next()) {
                    (Some(a), Some(b), None) => Ok((a.to_string(), b.to_string())),
                    _ => Err(ModelError::Tokenizer(format!("malformed merge line {line:?}"))),
                }
            })
            .collect::<Result<_, _>>()?;
        if merges.len() != NUM_MERGES {
            return Err(ModelError::Tokenizer(format!(
                "the vocabulary has {} merges, CLIP needs {NUM_MERGES}",
                merges.len()
            )));
        }
        // The vocabulary in CLIP's order: the 256 byte symbols (the GPT-2 byte-to-unicode map, whose
        // code points increase in CLIP's order), the same with `</w>`, the merges, the two specials.
        let mut byte_symbols: Vec<char> = ByteLevel::alphabet().into_iter().collect();
        byte_symbols.sort_unstable();
        let mut ordered: Vec<String> = byte_symbols.iter().map(|c| c.to_string()).collect();
        ordered.extend(byte_symbols.iter().map(|c| format!("{c}</w>")));
        ordered.extend(merges.iter().map(|(a, b)| format!("{a}{b}")));
        ordered.push("<start_of_text>".to_string());
        ordered.push("<end_of_text>".to_string());
        let vocab: Vocab = ordered.into_iter().enumerate().map(|(id, token)| (token, id as u32)).collect();
        if vocab.get("<end_of_text>") != Some(&END_OF_TEXT_ID) {
            return Err(ModelError::Tokenizer("the vocabulary does not give <end_of_text> id 49407".into()));
        }
        let bpe = BPE::builder()
            .vocab_and_merges(vocab, merges)
            .end_of_word_suffix("</w>".to_string())
            .build()
            .map_err(|e| ModelError::Tokenizer(format!("building the BPE model: {e}")))?;
        let tk = |e: tokenizers::Error| ModelError::Tokenizer(e.to_string());
        let normalizer = NormalizerSequence::new(vec![
            NFC.into(),
            Replace::new(tokenizers::normalizers::replace::ReplacePattern::Regex(r"\s+".into()), " ")
                .map_err(tk)?
                .into(),
            Strip::new(true, true).into(),
            Lowercase.into(),
        ]);
        let pre_tokenizer = PreTokenizerSequence::new(vec![
            Split::new(SplitPattern::Regex(CLIP_SPLIT_PATTERN.into()), SplitDelimiterBehavior::Removed, true)
                .map_err(tk)?
                .into(),
            ByteLevel::new(false, false, false).into(),
        ]);
        let post_processor = TemplateProcessing::builder()
            .try_single("<start_of_text> $A <end_of_text>")
            .map_err(|e| ModelError::Tokenizer(e.to_string()))?
            .special_tokens(vec![("<start_of_text>", START_OF_TEXT_ID), ("<end_of_text>", END_OF_TEXT_ID)])
            .build()
            .map_err(|e| ModelError::Tokenizer(e.to_string()))?;
        let mut tokenizer = Tokenizer::new(bpe);
        tokenizer
            .with_normalizer(Some(normalizer))
            .with_pre_tokenizer(Some(pre_tokenizer))
            .with_post_processor(Some(post_processor))
            .with_truncation(Some(TruncationParams {
                direction: TruncationDirection::Right,
                max_length: CONTEXT_LENGTH,
                strategy: TruncationStrategy::LongestFirst,
                stride: 0,
            }))
            .map_err(tk)?
            .with_padding(Some(PaddingParams {
                strategy: PaddingStrategy::Fixed(CONTEXT_LENGTH),
                direction: PaddingDirection::Right,
                pad_to_multiple_of: None,
                pad_id: PAD_ID,
                pad_type_id: 0,
                pad_token: "!".to_string(),
            }));
        Ok(Self { tokenizer })
    }

    /// The 77 token ids of `text` (start, BPE tokens, end, zeros).
    pub fn encode(&self, text: &str) -> Result<Vec<i64>, ModelError> {
        let encoding =
            self.tokenizer.encode(text, true).map_err(|e| ModelError::Tokenizer(format!("{text:?}: {e}")))?;
        let ids: Vec<i64> = encoding.get_ids().iter().map(|&id| i64::from(id)).collect();
        if ids.len() != CONTEXT_LENGTH {
            return Err(ModelError::Tokenizer(format!(
                "{text:?} gave {} ids, not {CONTEXT_LENGTH}",
                ids.len()
            )));
        }
        Ok(ids)
    }

    /// The ids up to and including the end token (the unpadded form, as golden files store it).
    pub fn encode_unpadded(&self, text: &str) -> Result<Vec<i64>, ModelError> {
        let mut ids = self.encode(text)?;
        if let Some(end) = ids.iter().position(|&id| id == i64::from(END_OF_TEXT_ID)) {
            ids.truncate(end + 1);
        }
        Ok(ids)
    }
}

/// Embeddings of K texts, row-major K x `dim`, each row L2-normalised.
#[derive(Debug, Clone, PartialEq)]
pub struct TextEmbeddings {
    /// Embedding dimension C.
    pub dim: usize,
    /// K * `dim` values.
    pub data: Vec<f32>,
}

impl TextEmbeddings {
    /// Number of texts.
    pub fn len(&self) -> usize {
        self.data.len().checked_div(self.dim).unwrap_or(0)
    }

    /// True when there are no texts.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// The embedding of text `i`.
    pub fn row(&self, i: usize) -> Option<&[f32]> {
        self.data.get(i * self.dim..(i + 1) * self.dim)
    }
}

/// The cosine of `phrase`'s embedding with each of `others`' (both L2-normalised: the dot product).
pub fn text_cosines(
    encoder: &mut dyn TextEncoder,
    phrase: &str,
    others: &[String],
) -> Result<Vec<f32>, ModelError> {
    let mut texts: Vec<&str> = Vec::with_capacity(others.len() + 1);
    texts.push(phrase);
    texts.extend(others.iter().map(String::as_str));
    let e = encoder.encode(&texts)?;
    let mismatch = || ModelError::InvalidInput(format!("{} embeddings for {} texts", e.len(), texts.len()));
    if e.len() != texts.len() {
        return Err(mismatch());
    }
    let first = e.row(0).ok_or_else(mismatch)?;
    let cosines = (1..texts.len())
        .map(|i| e.row(i).map(|row| row.iter().zip(first).map(|(a, b)| a * b).sum()).ok_or_else(mismatch))
        .collect::<Result<Vec<f32>, _>>()?;
    Ok(cosines)
}

/// Text -> L2-normalised embedding in the visual features' space.
pub trait TextEncoder: Send {
    /// Embedding dimension C.
    fn dim(&self) -> usize;
    /// The embeddings of `texts`, in order.
    fn encode(&mut self, texts: &[&str]) -> Result<TextEmbeddings, ModelError>;
}

/// Config of the ONNX CLIP text encoder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TextEncoderConfig {
    /// The text tower in the contract's form (`models/export_clip_text.py`).
    pub model_path: PathBuf,
    /// The BPE vocabulary file; None means the copy compiled into the crate.
    pub vocab_path: Option<PathBuf>,
    /// Session options.
    pub runtime: RuntimeOptions,
    /// Most texts sent to the model in one run.
    pub max_batch: usize,
}

impl Default for TextEncoderConfig {
    fn default() -> Self {
        Self {
            model_path: PathBuf::from("models/clip_text_vit_b32.onnx"),
            vocab_path: None,
            runtime: RuntimeOptions::default(),
            max_batch: 64,
        }
    }
}

/// The ONNX CLIP text tower with a per-string cache.
pub struct OnnxTextEncoder {
    tokenizer: ClipTokenizer,
    session: Session,
    dim: usize,
    max_batch: usize,
    cache: HashMap<String, Vec<f32>>,
    model_runs: u64,
}

impl std::fmt::Debug for OnnxTextEncoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnnxTextEncoder")
            .field("dim", &self.dim)
            .field("cached", &self.cache.len())
            .field("model_runs", &self.model_runs)
            .finish_non_exhaustive()
    }
}

impl OnnxTextEncoder {
    /// Loads the model and checks it against the text-encoder contract (C must be fixed).
    pub fn load(config: &TextEncoderConfig) -> Result<Self, ModelError> {
        if config.max_batch == 0 {
            return Err(ModelError::Config("text encoder max_batch must be at least 1".into()));
        }
        let tokenizer = match &config.vocab_path {
            Some(path) => ClipTokenizer::from_vocab_file(path)?,
            None => ClipTokenizer::bundled()?,
        };
        let path = &config.model_path;
        let session = open_session(
            path,
            &config.runtime,
            "text encoder",
            "export it with models/export_clip_text.py, see models/README.md",
        )?;
        let contract = ModelContract::of(ModelKind::TextEncoder);
        let shapes = contract.check(&session, path)?;
        let dim = match shapes.outputs[0].get(1) {
            Some(&c) if c > 0 => c as usize,
            _ => {
                return Err(contract.shape_error(
                    path,
                    "embeddings",
                    "f32 [K,C] with C fixed".into(),
                    "a dynamic C".into(),
                ))
            }
        };
        Ok(Self {
            tokenizer,
            session,
            dim,
            max_batch: config.max_batch,
            cache: HashMap::new(),
            model_runs: 0,
        })
    }

    /// The tokenizer in use.
    pub fn tokenizer(&self) -> &ClipTokenizer {
        &self.tokenizer
    }

    /// How many times the model has been run (cached texts do not run it).
    pub fn model_runs(&self) -> u64 {
        self.model_runs
    }

    /// Number of cached texts.
    pub fn cached(&self) -> usize {
        self.cache.len()
    }

    /// Drops the cache.
    pub fn clear_cache(&mut self) {
        self.cache.clear();
    }

    fn run_batch(&mut self, texts: &[&str]) -> Result<(), ModelError> {
        let mut ids = Vec::with_capacity(texts.len() * CONTEXT_LENGTH);
        for text in texts {
            ids.extend(self.tokenizer.encode(text)?);
        }
        let input = TensorRef::from_array_view(([texts.len(), CONTEXT_LENGTH], ids.as_slice()))
            .map_err(|e| ModelError::ort("preparing token ids", e))?;
        let outputs = self
            .session
            .run(ort::inputs!["token_ids" => input])
            .map_err(|e| ModelError::ort("running the text encoder", e))?;
        let (shape, data) = outputs["embeddings"]
            .try_extract_tensor::<f32>()
            .map_err(|e| ModelError::ort("reading text embeddings", e))?;
        if shape.len() != 2 || shape[0] as usize != texts.len() || shape[1] as usize != self.dim {
            return Err(ModelError::InvalidInput(format!(
                "text encoder returned shape {:?} for {} texts of dim {}",
                &shape[..],
                texts.len(),
                self.dim
            )));
        }
        for (text, row) in texts.iter().zip(data.chunks_exact(self.dim)) {
            let mut embedding = row.to_vec();
            l2_normalise(&mut embedding);
            self.cache.insert((*text).to_string(), embedding);
        }
        self.model_runs += 1;
        tracing::debug!(texts = texts.len(), cached = self.cache.len(), "text encoder ran");
        Ok(())
    }
}

impl TextEncoder for OnnxTextEncoder {
    fn dim(&self) -> usize {
        self.dim
    }

    fn encode(&mut self, texts: &[&str]) -> Result<TextEmbeddings, ModelError> {
        let mut missing: Vec<&str> = Vec::new();
        for text in texts {
            if !self.cache.contains_key(*text) && !missing.contains(text) {
                missing.push(text);
            }
        }
        let batch = self.max_batch;
        for chunk in missing.chunks(batch) {
            self.run_batch(chunk)?;
        }
        let mut data = Vec::with_capacity(texts.len() * self.dim);
        for text in texts {
            let row = self
                .cache
                .get(*text)
                .ok_or_else(|| ModelError::InvalidInput(format!("no embedding computed for {text:?}")))?;
            data.extend_from_slice(row);
        }
        Ok(TextEmbeddings { dim: self.dim, data })
    }
}

/// Scales `v` to unit length (a zero vector stays zero).
pub(crate) fn l2_normalise(v: &mut [f32]) {
    let norm = v.iter().map(|x| x * x).sum::<f32>().sqrt();
    if norm > 1e-12 {
        v.iter_mut().for_each(|x| *x /= norm);
    }
}

/// A text encoder for unit tests of the wiring: one-hot embeddings of dimension `.1`, one per
/// text in order of first appearance (`.0` lists them).
#[cfg(test)]
pub(crate) mod test_support {
    use super::{ModelError, TextEmbeddings, TextEncoder};

    pub(crate) struct OneHot(pub Vec<String>, pub usize);

    impl TextEncoder for OneHot {
        fn dim(&self) -> usize {
            self.1
        }
        fn encode(&mut self, texts: &[&str]) -> Result<TextEmbeddings, ModelError> {
            let mut data = Vec::new();
            for text in texts {
                let index = match self.0.iter().position(|l| l == text) {
                    Some(i) => i,
                    None => {
                        self.0.push(text.to_string());
                        self.0.len() - 1
                    }
                };
                let mut row = vec![0.0; self.1];
                row[index] = 1.0;
                data.extend(row);
            }
            Ok(TextEmbeddings { dim: self.1, data })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_ids_of_platform_md() {
        let t = ClipTokenizer::bundled().unwrap();
        assert_eq!(t.encode_unpadded("chair").unwrap(), vec![49406, 4269, 49407]);
        assert_eq!(t.encode_unpadded("green chair").unwrap(), vec![49406, 1901, 4269, 49407]);
        assert_eq!(
            t.encode_unpadded("the red chair ahead").unwrap(),
            vec![49406, 518, 736, 4269, 3158, 49407]
        );
        let padded = t.encode("box").unwrap();
        assert_eq!(padded.len(), 77);
        assert_eq!(&padded[..3], &[49406, 2063, 49407]);
        assert!(padded[3..].iter().all(|&id| id == 0));
    }

    #[test]
    fn corrupt_vocabulary_is_an_error() {
        assert!(ClipTokenizer::from_vocab_gz(b"not gzip").is_err());
    }

    #[test]
    fn normalise_keeps_zero_vectors() {
        let mut v = vec![0.0f32; 4];
        l2_normalise(&mut v);
        assert_eq!(v, vec![0.0; 4]);
        let mut w = vec![3.0f32, 4.0];
        l2_normalise(&mut w);
        assert!((w[0] - 0.6).abs() < 1e-6 && (w[1] - 0.8).abs() < 1e-6);
    }
}
