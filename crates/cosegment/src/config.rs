//! Co-segmentation presets (`configs/coseg-*.toml`).
use serde::{Deserialize, Serialize};

use crate::CosegError;

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CosegConfig {
    pub name: String,
    /// Upper bound on the parts per shape; labels left empty are dropped.
    pub k: usize,
    pub classifier: ClassifierConfig,
    pub loss: LossConfig,
    pub schedule: Schedule,
    /// Which maps the final labels are the argmax of.
    #[serde(default)]
    pub labels: LabelSource,
    /// Regions of a mesh, bounded by its valleys (`coseg_geometry::oversegment`), over which
    /// the final labels are made whole: each point takes the majority label of the points in
    /// its region. 0 (the default, and the authors'): the labels as the maps' argmax. Shapes
    /// sampled from point clouds are left as they are.
    #[serde(default)]
    pub regions: usize,
    /// Two labels whose points are each other's mirror image across the shapes' plane of
    /// symmetry are made one (`crate::merge_mirrored_labels`): a left and a right wing are one
    /// part. Off by default (the authors have no such step).
    #[serde(default)]
    pub merge_mirrored: bool,
    #[serde(default)]
    pub ablation: Ablation,
}

/// The maps whose argmax over K labels each point once the optimisation is done.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum LabelSource {
    /// The recomposed maps, each proposal refined by the frozen prior (what the loss sees).
    #[default]
    Refined,
    /// The classifier's own proposals.
    Proposals,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClassifierConfig {
    /// Hidden widths between the backbone's per-point features and the K-way output.
    pub head: Vec<usize>,
    /// Scales every MLP width of the backbone (the prior preset's whole-shape encoder). Its
    /// levels stay the prior's, so it still reuses the shapes' grouping plans.
    #[serde(default = "full_width")]
    pub backbone_width: f64,
    /// Drops the raw-point branches of an MRG backbone (single-scale grouping, as the
    /// authors' classifier).
    #[serde(default)]
    pub backbone_single_scale: bool,
}

fn full_width() -> f64 {
    1.0
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Rank {
    /// σ2, the paper.
    Sigma2,
    /// σ2/σ1, the authors' code.
    Ratio,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Recompose {
    /// Divide each refined map by their sum over K (the authors).
    L1,
    /// Softmax over K of the refined maps' logits (the paper).
    Softmax,
}

#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sharpen {
    pub threshold: f64,
    pub power: f64,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LossConfig {
    pub rank: Rank,
    pub recompose: Recompose,
    /// Weight w of `w · exp(−mean max_k P)`.
    pub confidence: f64,
    /// Weight of the mean over points of `1 − max_k r_k` (points no refined part claims).
    pub completeness: f64,
    pub sharpen: Option<Sharpen>,
    /// Which label pairs the contrastive term `min_{i≠j} r(M_i ⊕ M_j)` takes its minimum over.
    #[serde(default)]
    pub pairs: LabelPairs,
    /// A label's refined map in a shape is scaled by `min(1, m / presence)`, m the label's
    /// share of the shape in the proposals. A prior whose MSG encoder sees the points alone
    /// describes the part by a foreground average, which is blind to how much of the shape
    /// the indicator holds: a label the classifier has all but dropped from a shape (or a
    /// one-hot label absent from it: an all-zero indicator) is refined as if it held a
    /// whole part, and takes points from the labels that do. None: no scaling.
    #[serde(default)]
    pub presence: Option<f64>,
    /// How a label's part descriptor in a shape pools the point features under its map
    /// (`"max"`, the default and the paper's, in every shipped preset; `"mean"` measured in
    /// bench/README.md, "Part descriptors pooled by the mean").
    #[serde(default)]
    pub pooling: Pooling,
    /// Weight of where a part lies in its descriptor: each row of `M_i` gets the part's
    /// centroid and spread per axis (weighted by its map), scaled by this weight times the
    /// descriptors' mean norm, and by the part's presence in the shape (an absent label's
    /// row stays zero, as its pooled features are). None: features alone.
    #[serde(default)]
    pub place: Option<f64>,
}

/// How a part descriptor `M_i`'s row (one shape, one label) pools its points' features.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Pooling {
    /// The max over points of the part-weighted features (paper and code).
    #[default]
    Max,
    /// The part-weighted mean of the features.
    Mean,
}

impl Pooling {
    /// As a preset spells it (`[loss] pooling`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Max => "max",
            Self::Mean => "mean",
        }
    }
}

/// The pairs of labels the contrastive term compares.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum LabelPairs {
    /// Pairs of labels that some shape of the minibatch uses (on at least
    /// [`USED_LABEL_SHARE`] of its points). An unused label's descriptors are zero rows, so a
    /// pair with it has the other label's own low rank: with every pair, one unused label
    /// pins the minimum there and the term rewards nothing, which filled K instead of
    /// bounding it (Labeled PSB, K = 5 on shapes of 2 parts: all 5 labels used) or left the
    /// demo's chairs (K = 4, mostly 3 parts) in one part. While fewer than two labels are
    /// used, every pair: with nothing to contrast, a collapsed set would stay collapsed.
    #[default]
    Used,
    /// Every pair, as the authors' code (whose K is the set's exact part count).
    All,
}

/// A label is in use in a minibatch when it wins this share of some shape's points (half of
/// the smallest part the priors train on).
pub const USED_LABEL_SHARE: f64 = 0.025;

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Schedule {
    /// Shapes per optimisation step, drawn from the set and reshuffled every epoch.
    pub minibatch: usize,
    pub epochs: usize,
    pub learning_rate: f64,
    pub seed: u64,
    /// Epochs of fitting a fresh classifier to one K-means clustering of the whole set's
    /// points (in the frozen prior's whole-shape feature space) before the co-segmentation
    /// loss takes over; 0: start from random weights. The clustering spans the set, so it
    /// starts every shape in one label space, and it splits shapes where the prior's features
    /// do: a random start's near-uniform proposals are what the frozen prior refines to
    /// nothing, and the loss then settles on one part per shape.
    #[serde(default)]
    pub kmeans_init_epochs: usize,
    /// Optimisations of the set from this many seeds (the preset's first, then seeds derived
    /// from it); the labelling whose co-segmentation loss is lowest is kept (no ground truth
    /// involved). 1: one optimisation, as before restarts existed.
    #[serde(default = "one_restart")]
    pub restarts: usize,
    /// What the restarts' labellings become: the one of lowest loss, or a vote of all of them.
    #[serde(default)]
    pub restart_choice: RestartChoice,
}

/// How several restarts of one set give its labels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum RestartChoice {
    /// The labelling whose co-segmentation loss is lowest.
    #[default]
    LowestLoss,
    /// Every restart's labels matched into the lowest-loss one's label space (Hungarian over
    /// the set's points, as the stitch matches overlapping batches) and voted per point; ties
    /// go to the lowest-loss labelling, whose classifier is the one kept.
    Vote,
}

fn one_restart() -> usize {
    1
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Descriptor {
    /// The prior's MSG point features (paper and code).
    #[default]
    Msg,
    /// The prior's whole-shape (MRG / SSG) point features (the ablation).
    Shape,
}

/// The paper's ablation switches. "Prior trained without noise" is a prior preset with
/// `noise = { kind = "flip", min = 0.0, max = 0.0 }`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ablation {
    pub prior: bool,
    pub contrastive: bool,
    pub descriptor: Descriptor,
}

impl Default for Ablation {
    fn default() -> Self {
        Self { prior: true, contrastive: true, descriptor: Descriptor::Msg }
    }
}

impl CosegConfig {
    pub fn from_file(path: &std::path::Path) -> Result<Self, CosegError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| CosegError::Io { file: file.clone(), source })?;
        Self::from_toml_str(&text, &file)
    }

    pub fn from_toml_str(text: &str, file: &str) -> Result<Self, CosegError> {
        let config: Self =
            toml::from_str(text).map_err(|e| CosegError::Config { file: file.into(), message: e.to_string() })?;
        let bad = |message: &str| Err(CosegError::Config { file: file.into(), message: message.into() });
        if config.k < 2 {
            return bad("k must be at least 2");
        }
        if config.classifier.head.is_empty() || config.classifier.head.contains(&0) {
            return bad("classifier.head must be a non-empty list of positive widths");
        }
        if !(config.classifier.backbone_width > 0.0 && config.classifier.backbone_width <= 4.0) {
            return bad("classifier.backbone_width must be in (0, 4]");
        }
        let s = &config.schedule;
        if s.minibatch < 2 || s.epochs == 0 || s.learning_rate <= 0.0 {
            return bad("schedule needs minibatch >= 2, epochs >= 1 and learning_rate > 0");
        }
        if s.restarts == 0 {
            return bad("schedule.restarts must be at least 1");
        }
        let l = &config.loss;
        if l.confidence < 0.0 || l.completeness < 0.0 {
            return bad("loss weights must be >= 0");
        }
        if let Some(sh) = l.sharpen
            && !(sh.threshold >= 0.0 && sh.threshold < 1.0 && sh.power > 0.0)
        {
            return bad("loss.sharpen needs 0 <= threshold < 1 and power > 0");
        }
        if let Some(share) = l.presence
            && !(share > 0.0 && share <= 1.0)
        {
            return bad("loss.presence must be in (0, 1]");
        }
        if let Some(w) = l.place
            && !(w >= 0.0 && w.is_finite())
        {
            return bad("loss.place must be >= 0");
        }
        Ok(config)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_presets_parse_and_bad_ones_name_the_problem() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
        let authors = CosegConfig::from_file(&dir.join("coseg-authors.toml")).unwrap();
        assert_eq!((authors.k, authors.schedule.minibatch, authors.schedule.epochs), (3, 6, 300));
        assert_eq!(authors.loss.rank, Rank::Ratio);
        assert_eq!(authors.loss.sharpen, Some(Sharpen { threshold: 0.26, power: 8.0 }));
        let fast = CosegConfig::from_file(&dir.join("coseg-fast.toml")).unwrap();
        assert!(fast.schedule.epochs < authors.schedule.epochs);
        let text = std::fs::read_to_string(dir.join("coseg-fast.toml")).unwrap();
        let err = CosegConfig::from_toml_str(&text.replace("k = 3", "k = 1"), "x.toml").unwrap_err().to_string();
        assert_eq!(err, "x.toml: k must be at least 2");
        let err = CosegConfig::from_toml_str(&text.replace("rank = \"ratio\"", "rank = \"sigma3\""), "x.toml")
            .unwrap_err()
            .to_string();
        assert!(err.starts_with("x.toml") && err.contains("sigma3"), "{err}");
        let zero = text.replace("head = [64, 16]", "head = [64, 16]\nbackbone_width = 0.0");
        let err = CosegConfig::from_toml_str(&zero, "x.toml").unwrap_err().to_string();
        assert_eq!(err, "x.toml: classifier.backbone_width must be in (0, 4]");
        assert_eq!(fast.loss.presence, Some(0.05));
        assert_eq!(authors.loss.presence, None);
        let err = CosegConfig::from_toml_str(&text.replace("presence = 0.05", "presence = 0.0"), "x.toml")
            .unwrap_err()
            .to_string();
        assert_eq!(err, "x.toml: loss.presence must be in (0, 1]");
        assert_eq!((fast.loss.pooling, authors.loss.pooling), (Pooling::Max, Pooling::Max));
        for pooling in [Pooling::Max, Pooling::Mean] {
            assert_eq!(serde_json::to_string(&pooling).unwrap(), format!("\"{}\"", pooling.name()));
        }
        let mean = text.replace("presence = 0.05", "presence = 0.05\npooling = \"mean\"");
        assert_eq!(CosegConfig::from_toml_str(&mean, "x.toml").unwrap().loss.pooling, Pooling::Mean);
        let err = CosegConfig::from_toml_str(
            &text.replace("presence = 0.05", "presence = 0.05\npooling = \"median\""),
            "x.toml",
        )
        .unwrap_err()
        .to_string();
        assert!(err.starts_with("x.toml") && err.contains("median"), "{err}");
        assert_eq!(fast.loss.place, None);
        let place = text.replace("presence = 0.05", "presence = 0.05\nplace = 1.0");
        assert_eq!(CosegConfig::from_toml_str(&place, "x.toml").unwrap().loss.place, Some(1.0));
        let err =
            CosegConfig::from_toml_str(&text.replace("presence = 0.05", "presence = 0.05\nplace = -1.0"), "x.toml")
                .unwrap_err()
                .to_string();
        assert!(err.contains("loss.place"), "{err}");
    }
}
