//! Prior presets. Every size of the network is read from the preset file; none is a
//! constant in code.
use serde::Deserialize;

use crate::PriorError;

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PriorConfig {
    pub name: String,
    /// Points per shape the network is built for.
    pub points: usize,
    /// The encoder whose features, averaged over the noisy part indicator, describe the part.
    pub msg: MsgConfig,
    /// The encoder that sees the whole shape.
    pub shape_encoder: ShapeEncoder,
    pub head: HeadConfig,
    pub training: TrainingConfig,
}

/// Multi-scale grouping: one set abstraction with several radii around the same centroids,
/// then propagation back to every point.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MsgConfig {
    pub centroids: usize,
    pub scales: Vec<Scale>,
    /// Widths of the feature-propagation MLP; the last is the per-point feature size.
    pub propagation: Vec<usize>,
    /// Whether the MSG encoder takes the indicator as a feature channel (true, the default:
    /// every preset before December 2026) or sees the points alone (false: the authors' code,
    /// `condEncoderMSG(shape, None)`, and the paper's text), the indicator then entering only
    /// through the foreground average. Without it the MSG features are the shape's own, so a
    /// frozen prior computes them once per shape instead of once per proposal map.
    #[serde(default = "sees_indicator")]
    pub indicator: bool,
}

fn sees_indicator() -> bool {
    true
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scale {
    pub radius: f32,
    pub samples: usize,
    pub mlp: Vec<usize>,
}

/// One set-abstraction level; without `centroids` it groups all points into one.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SaLevel {
    pub centroids: Option<usize>,
    #[serde(default)]
    pub radius: f32,
    #[serde(default)]
    pub samples: usize,
    pub mlp: Vec<usize>,
    /// MRG only: the PointNet over the raw points of the same region.
    pub raw_mlp: Option<Vec<usize>>,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum ShapeEncoder {
    /// Single-scale grouping (the authors' code).
    Ssg { levels: Vec<SaLevel>, propagation: Vec<Vec<usize>>, out: usize },
    /// Multi-resolution grouping (the paper).
    Mrg { levels: Vec<SaLevel>, propagation: Vec<Vec<usize>>, out: usize },
}

impl ShapeEncoder {
    pub fn levels(&self) -> &[SaLevel] {
        match self {
            ShapeEncoder::Ssg { levels, .. } | ShapeEncoder::Mrg { levels, .. } => levels,
        }
    }

    pub fn propagation(&self) -> &[Vec<usize>] {
        match self {
            ShapeEncoder::Ssg { propagation, .. } | ShapeEncoder::Mrg { propagation, .. } => propagation,
        }
    }

    pub fn is_mrg(&self) -> bool {
        matches!(self, ShapeEncoder::Mrg { .. })
    }

    /// The same levels (so the same grouping plans) with every MLP width scaled by `width`
    /// (at least 1 channel each), and with MRG's raw-point branches dropped when
    /// `single_scale`: a cheaper encoder of the same shapes, e.g. a classifier's backbone.
    pub fn narrowed(&self, width: f64, single_scale: bool) -> ShapeEncoder {
        let scale = |w: &usize| ((*w as f64 * width).round() as usize).max(1);
        let widths = |ws: &[usize]| ws.iter().map(scale).collect::<Vec<_>>();
        let levels = self
            .levels()
            .iter()
            .map(|l| SaLevel {
                mlp: widths(&l.mlp),
                raw_mlp: l.raw_mlp.as_deref().map(widths).filter(|_| !single_scale),
                ..l.clone()
            })
            .collect();
        let propagation = self.propagation().iter().map(|p| widths(p)).collect();
        let out = match self {
            ShapeEncoder::Ssg { out, .. } | ShapeEncoder::Mrg { out, .. } => scale(out),
        };
        if single_scale || !self.is_mrg() {
            ShapeEncoder::Ssg { levels, propagation, out }
        } else {
            ShapeEncoder::Mrg { levels, propagation, out }
        }
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeadConfig {
    /// Hidden widths between the concatenated features and the 2-way output.
    pub layers: Vec<usize>,
    pub dropout: f64,
    /// Also give the head each point's own MSG feature (which sees the noisy indicator in the
    /// point's neighbourhood), not only the part's foreground average: a local vote against
    /// scattered flips. Off in the paper's and the authors' presets.
    #[serde(default)]
    pub point_features: bool,
}

/// How the clean indicator is corrupted during training.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum Noise {
    /// The paper: flip a fraction in [min, max] of the indicator (background in, foreground
    /// out, including points near the boundary).
    Flip { min: f64, max: f64 },
    /// The authors' code: soft jitter of at most `max` towards the other class.
    Jitter { max: f64 },
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainingConfig {
    pub noise: Noise,
    /// NLL weights of [background, foreground].
    pub class_weights: [f64; 2],
    pub learning_rate: f64,
    pub batch: usize,
    pub epochs: usize,
    pub seed: u64,
    /// Parts smaller than this fraction of a shape's points are not trained on (a screw, one
    /// slat: not the parts co-segmentation looks for, and a few points carry no shape).
    #[serde(default = "default_min_part")]
    pub min_part: f64,
    /// When set, each batch takes its samples from about this many shapes (runs of
    /// `batch / shapes_per_batch` parts of one shape, the runs shuffled), so the whole-shape
    /// encoder, which sees the shape but not the part, runs once per distinct shape instead of
    /// once per sample. Unset: samples are shuffled freely, as the authors' code does.
    #[serde(default)]
    pub shapes_per_batch: Option<usize>,
    /// When set, each human or component segmentation also gives the union of every group of
    /// its parts that are copies of one another (a chair's legs, its two arms: see
    /// `samples::copy_groups`) as one more part. People and component collections cut a
    /// chair's legs one by one, each under `min_part`, where a co-segmentation's part is all of
    /// them; label-free cuts get no unions.
    #[serde(default)]
    pub unions_of_copies: bool,
    /// When set, every epoch sees every training shape turned about the up axis and
    /// stretched per axis anew (`augment::augmented`): the prior's few shapes stand for a
    /// category in any orientation and proportion.
    #[serde(default)]
    pub augment: Option<Augmentation>,
}

/// `[training] augment`: the random turn and stretch of a training shape, drawn per shape and
/// epoch.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Augmentation {
    /// Largest turn about the up axis (y), in degrees: the angle is uniform in
    /// [-rotate, rotate].
    #[serde(default)]
    pub rotate: f64,
    /// Largest stretch of one axis: each axis is scaled by (1 + stretch)^u, u uniform in
    /// [-1, 1], before the shape is put back into the unit ball.
    #[serde(default)]
    pub stretch: f64,
}

impl Augmentation {
    /// The turns `rotate` may ask for, in degrees (a preset's, or a job's `[prior] turn`).
    pub const ROTATE_RANGE: std::ops::RangeInclusive<f64> = 0.0..=180.0;
}

/// Which parts of a category's segmentations the prior trains on (`PriorConfig::part_rules`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PartRules {
    /// Parts with fewer points are left out.
    pub min_points: usize,
    /// Unions of parts that are copies of one another are added (`[training] unions_of_copies`).
    pub unions_of_copies: bool,
}

fn default_min_part() -> f64 {
    0.01
}

impl PriorConfig {
    /// The smallest part, in points, that training and evaluation use.
    pub fn min_part_points(&self) -> usize {
        ((self.points as f64 * self.training.min_part).ceil() as usize).max(1)
    }

    /// Which parts of the training data are samples: training and evaluation use the same.
    pub fn part_rules(&self) -> PartRules {
        PartRules { min_points: self.min_part_points(), unions_of_copies: self.training.unions_of_copies }
    }

    pub fn from_file(path: &std::path::Path) -> Result<Self, PriorError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| PriorError::Io { file: file.clone(), source })?;
        Self::from_toml_str(&text, &file)
    }

    /// Parses and validates a preset; `file` names it in errors.
    pub fn from_toml_str(text: &str, file: &str) -> Result<Self, PriorError> {
        let config: PriorConfig =
            toml::from_str(text).map_err(|e| PriorError::Config { file: file.to_string(), message: e.to_string() })?;
        config.validate().map_err(|message| PriorError::Config { file: file.to_string(), message })?;
        Ok(config)
    }

    fn validate(&self) -> Result<(), String> {
        let nonempty = |what: &str, v: &[usize]| {
            if v.is_empty() || v.contains(&0) {
                Err(format!("{what} must be a non-empty list of positive widths"))
            } else {
                Ok(())
            }
        };
        if self.points == 0 {
            return Err("points must be positive".into());
        }
        if self.msg.centroids == 0 || self.msg.centroids > self.points {
            return Err(format!("msg.centroids must be in 1..={}", self.points));
        }
        if self.msg.scales.is_empty() {
            return Err("msg.scales must list at least one scale".into());
        }
        for (i, s) in self.msg.scales.iter().enumerate() {
            if s.radius <= 0.0 || !s.radius.is_finite() || s.samples == 0 {
                return Err(format!("msg.scales[{i}] needs radius > 0 and samples > 0"));
            }
            nonempty(&format!("msg.scales[{i}].mlp"), &s.mlp)?;
        }
        nonempty("msg.propagation", &self.msg.propagation)?;
        let levels = self.shape_encoder.levels();
        if levels.is_empty() {
            return Err("shape_encoder.levels must list at least one level".into());
        }
        let mut available = self.points;
        for (i, level) in levels.iter().enumerate() {
            nonempty(&format!("shape_encoder.levels[{i}].mlp"), &level.mlp)?;
            match level.centroids {
                Some(m) => {
                    if m == 0 || m > available {
                        return Err(format!("shape_encoder.levels[{i}].centroids must be in 1..={available}"));
                    }
                    if level.radius <= 0.0 || !level.radius.is_finite() || level.samples == 0 {
                        return Err(format!("shape_encoder.levels[{i}] needs radius > 0 and samples > 0"));
                    }
                    available = m;
                }
                None if i + 1 != levels.len() => {
                    return Err(format!("shape_encoder.levels[{i}] groups all points; only the last level may"));
                }
                None => {}
            }
            match (&level.raw_mlp, self.shape_encoder.is_mrg()) {
                (Some(raw), true) => nonempty(&format!("shape_encoder.levels[{i}].raw_mlp"), raw)?,
                (None, true) => return Err(format!("shape_encoder.levels[{i}] needs raw_mlp (kind = \"mrg\")")),
                (Some(_), false) => {
                    return Err(format!("shape_encoder.levels[{i}].raw_mlp is for kind = \"mrg\" only"));
                }
                (None, false) => {}
            }
        }
        if self.shape_encoder.propagation().len() != levels.len() {
            return Err(format!(
                "shape_encoder.propagation needs one MLP per level ({}), found {}",
                levels.len(),
                self.shape_encoder.propagation().len()
            ));
        }
        for (i, p) in self.shape_encoder.propagation().iter().enumerate() {
            nonempty(&format!("shape_encoder.propagation[{i}]"), p)?;
        }
        nonempty("head.layers", &self.head.layers)?;
        if !(0.0..1.0).contains(&self.head.dropout) {
            return Err("head.dropout must be in [0, 1)".into());
        }
        let t = &self.training;
        match t.noise {
            Noise::Flip { min, max } if !(0.0 <= min && min <= max && max < 1.0) => {
                return Err("training.noise flip needs 0 <= min <= max < 1".into());
            }
            Noise::Jitter { max } if !(0.0..1.0).contains(&max) => {
                return Err("training.noise jitter needs 0 <= max < 1".into());
            }
            _ => {}
        }
        if !(0.0..0.5).contains(&t.min_part) {
            return Err("training.min_part must be in [0, 0.5)".into());
        }
        if t.batch == 0 || t.epochs == 0 || t.learning_rate <= 0.0 || t.class_weights.iter().any(|w| *w <= 0.0) {
            return Err("training needs batch, epochs, learning_rate and class_weights all positive".into());
        }
        if let Some(a) = t.augment
            && !(Augmentation::ROTATE_RANGE.contains(&a.rotate) && (0.0..1.0).contains(&a.stretch))
        {
            return Err("training.augment needs rotate in [0, 180] degrees and stretch in [0, 1)".into());
        }
        if let Some(s) = t.shapes_per_batch
            && (s == 0 || s > t.batch)
        {
            return Err(format!("training.shapes_per_batch must be in 1..={} (the batch)", t.batch));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn presets() -> Vec<(String, String)> {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
        let mut out: Vec<(String, String)> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.file_name().unwrap().to_str().unwrap().starts_with("prior-"))
            .map(|p| (p.display().to_string(), std::fs::read_to_string(&p).unwrap()))
            .collect();
        out.sort();
        out
    }

    #[test]
    fn every_shipped_preset_is_valid_and_the_authors_sizes_are_read_from_it() {
        let presets = presets();
        assert_eq!(presets.len(), 5, "prior-authors, prior-fast-local, prior-fast, prior-paper-fast, prior-paper");
        for (file, text) in &presets {
            PriorConfig::from_toml_str(text, file).unwrap();
        }
        let authors = PriorConfig::from_toml_str(&presets[0].1, &presets[0].0).unwrap();
        assert_eq!(authors.name, "prior-authors");
        assert_eq!(authors.msg.scales.iter().map(|s| s.radius).collect::<Vec<_>>(), vec![0.05, 0.1, 0.2]);
        assert_eq!(authors.shape_encoder.levels()[2].mlp, vec![256, 256, 1024]);
        assert_eq!(authors.training.noise, Noise::Jitter { max: 0.05 });
        let paper = PriorConfig::from_toml_str(&presets[4].1, &presets[4].0).unwrap();
        assert_eq!(paper.name, "prior-paper");
        assert!(paper.shape_encoder.is_mrg());
        // prior-paper-fast is prior-paper's network and noise with a faster schedule.
        let paper_fast = PriorConfig::from_toml_str(&presets[3].1, &presets[3].0).unwrap();
        assert_eq!(paper_fast.name, "prior-paper-fast");
        for (fast, published) in [
            (format!("{:?}", paper_fast.msg), format!("{:?}", paper.msg)),
            (format!("{:?}", paper_fast.shape_encoder), format!("{:?}", paper.shape_encoder)),
            (format!("{:?}", paper_fast.head), format!("{:?}", paper.head)),
            (format!("{:?}", paper_fast.training.noise), format!("{:?}", paper.training.noise)),
        ] {
            assert_eq!(fast, published);
        }
        assert_eq!((paper_fast.training.epochs, paper_fast.training.shapes_per_batch), (6, Some(4)));
        assert!(!paper.head.point_features && !authors.head.point_features, "both keep the published head");
        let local = PriorConfig::from_toml_str(&presets[1].1, &presets[1].0).unwrap();
        assert!(local.head.point_features);
        // Only prior-fast, the benchmarks' preset, adds the unions of copies to its data.
        let fast = PriorConfig::from_toml_str(&presets[2].1, &presets[2].0).unwrap();
        assert_eq!(fast.name, "prior-fast");
        assert!(fast.part_rules().unions_of_copies);
        assert!(!authors.part_rules().unions_of_copies && !paper.part_rules().unions_of_copies);
    }

    #[test]
    fn invalid_presets_name_the_file_and_field() {
        let (file, text) = presets().remove(0);
        let cases = [
            (
                text.replace("centroids = 512\npropagation", "centroids = 4096\npropagation"),
                "msg.centroids must be in 1..=2048",
            ),
            (text.replace("{ mlp = [256, 256, 1024] }", "{ mlp = [] }"), "shape_encoder.levels[2].mlp"),
            (text.replace("kind = \"ssg\"", "kind = \"mrg\""), "needs raw_mlp"),
            (text.replace("dropout = 0.1", "dropout = 1.5"), "head.dropout"),
            (text.replace("batch = 16", "batch = 16\nbogus = 1"), "unknown field"),
            (text.replace("batch = 16", "batch = 16\nshapes_per_batch = 0"), "shapes_per_batch must be in 1..=16"),
            (text.replace("batch = 16", "batch = 16\nshapes_per_batch = 17"), "shapes_per_batch must be in 1..=16"),
            (
                text.replace("batch = 16", "batch = 16\naugment = { rotate = 270.0 }"),
                "augment needs rotate in [0, 180]",
            ),
            (text.replace("batch = 16", "batch = 16\naugment = { stretch = 1.0 }"), "stretch in [0, 1)"),
            (text.replace("batch = 16", "batch = 16\naugment = { turn = 90.0 }"), "unknown field"),
        ];
        for (bad, expected) in cases {
            let err = PriorConfig::from_toml_str(&bad, &file).unwrap_err().to_string();
            assert!(err.starts_with(&file) && err.contains(expected), "{err}");
        }
    }

    #[test]
    fn a_narrowed_encoder_keeps_the_levels_and_scales_the_widths() {
        let presets = presets();
        let paper = PriorConfig::from_toml_str(&presets[4].1, &presets[4].0).unwrap();
        assert!(paper.shape_encoder.is_mrg());
        let half = paper.shape_encoder.narrowed(0.5, true);
        assert!(!half.is_mrg());
        for (full, narrow) in paper.shape_encoder.levels().iter().zip(half.levels()) {
            assert_eq!((narrow.centroids, narrow.radius, narrow.samples), (full.centroids, full.radius, full.samples));
            assert_eq!(narrow.mlp, full.mlp.iter().map(|w| w / 2).collect::<Vec<_>>());
            assert_eq!(narrow.raw_mlp, None);
        }
        assert_eq!(half.propagation()[2], vec![64, 64, 64]);
        assert!(matches!(half, ShapeEncoder::Ssg { out: 64, .. }));
        // Full width, MRG kept: the same encoder.
        assert_eq!(paper.shape_encoder.narrowed(1.0, false), paper.shape_encoder);
    }
}
