//! The co-segmentation network and its loss (AdaCoSeg §4): a K-way per-point classifier
//! proposes parts, the frozen prior refines each, the refined maps are recomposed, and the
//! group consistency loss asks every label's part descriptors to be low-rank across the
//! shapes and every two labels' descriptors together to be high-rank.
use coseg_nn::pointnet::SharedMlp;
use coseg_nn::tch::{Kind, Tensor, nn};
use coseg_prior::{PartPrior, PlanBatch, PriorConfig, ShapeEncoderNet};

use crate::config::{LabelPairs, Pooling, USED_LABEL_SHARE};
use crate::{CosegConfig, Descriptor, Rank, Recompose};

/// The K-way classifier: the prior preset's whole-shape encoder as backbone (so it reuses the
/// shapes' grouping plans), narrowed as the preset says, then a shared MLP head and a K-way
/// output.
#[derive(Debug)]
pub struct PartClassifier {
    backbone: ShapeEncoderNet,
    head: SharedMlp,
    out: nn::Conv2D,
}

impl PartClassifier {
    pub fn new(vs: &nn::Path, prior: &PriorConfig, config: &CosegConfig) -> Self {
        let c = &config.classifier;
        let encoder = PriorConfig {
            shape_encoder: prior.shape_encoder.narrowed(c.backbone_width, c.backbone_single_scale),
            ..prior.clone()
        };
        let backbone = ShapeEncoderNet::new(&(vs / "backbone"), &encoder);
        let head = SharedMlp::new(&(vs / "head"), backbone.out, &config.classifier.head);
        let out = nn::conv2d(vs / "out", head.out, config.k as i64, 1, Default::default());
        Self { backbone, head, out }
    }

    /// `[B, K, N]` logits.
    pub fn forward_t(&self, plans: &PlanBatch, train: bool) -> Result<Tensor, coseg_prior::PriorError> {
        let features = self.backbone.forward_t(plans, train)?;
        Ok(self.head.forward_t(&features.unsqueeze(-1), train).apply(&self.out).squeeze_dim(-1))
    }
}

/// The loss terms of one step, as numbers (for progress and logs).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LossTerms {
    pub total: f64,
    /// `1 + max_i r(M_i) − min_{i≠j} r(M_i ⊕ M_j)` (without the last term when the
    /// contrastive ablation is off).
    pub group: f64,
    pub max_rank: f64,
    pub min_pair_rank: f64,
    pub confidence: f64,
    pub completeness: f64,
}

impl LossTerms {
    pub const ZERO: Self =
        Self { total: 0.0, group: 0.0, max_rank: 0.0, min_pair_rank: 0.0, confidence: 0.0, completeness: 0.0 };

    /// Term by term sum (for means over steps).
    #[must_use]
    pub fn plus(&self, other: &Self) -> Self {
        Self {
            total: self.total + other.total,
            group: self.group + other.group,
            max_rank: self.max_rank + other.max_rank,
            min_pair_rank: self.min_pair_rank + other.min_pair_rank,
            confidence: self.confidence + other.confidence,
            completeness: self.completeness + other.completeness,
        }
    }

    /// Every term times `factor`.
    #[must_use]
    pub fn scaled(&self, factor: f64) -> Self {
        Self {
            total: self.total * factor,
            group: self.group * factor,
            max_rank: self.max_rank * factor,
            min_pair_rank: self.min_pair_rank * factor,
            confidence: self.confidence * factor,
            completeness: self.completeness * factor,
        }
    }
}

/// What one forward pass of the whole model gives.
pub struct Forward {
    pub loss: Tensor,
    pub terms: LossTerms,
    /// `[B, K, N]` the final (recomposed) part maps.
    pub parts: Tensor,
    /// `[B]` per shape, the share of its points no refined part claims (the completeness
    /// term before its weight): `1 − max_k refined_k`, averaged over the shape's points.
    pub unclaimed: Tensor,
}

/// The frozen prior, and the whole-shape features of the shapes (computed once).
pub struct FrozenPrior<'a> {
    pub network: &'a PartPrior,
    /// `[C, N]` per shape of the set, from `PartPrior::shape_features`.
    pub shape_features: &'a [Tensor],
    /// `[C, N]` per shape of the set, from `PartPrior::shape_msg_features`, when the prior's
    /// MSG encoder does not see the indicator.
    pub msg_features: Option<&'a [Tensor]>,
}

fn rank_of(m: &Tensor, rank: Rank) -> Tensor {
    // The host's SVD (MKL) rounds by the host's instruction set, and the co-segmentation
    // carries its last bits into other labels (bench/README.md, session 39): the values and
    // vectors come from `coseg_nn::top_singular_values`, the same bits on every host.
    // Non-finite descriptors (a diverging run) have no SVD: the rank is then NaN, which the
    // loop reports and stops on.
    let Ok([s1, s2]) = coseg_nn::top_singular_values(m) else {
        return Tensor::from(f32::NAN);
    };
    match rank {
        Rank::Sigma2 => s2,
        Rank::Ratio => s2 / (s1 + 1e-8),
    }
}

/// Sharpens probabilities as the authors do: zero below `threshold`, raise to `power`, and
/// L1-normalise over K.
fn sharpen(p: &Tensor, threshold: f64, power: f64) -> Tensor {
    let kept = p * p.ge(threshold).to_kind(Kind::Float);
    let powered = kept.pow_tensor_scalar(power) + 1e-6;
    &powered / powered.sum_dim_intlist(&[1i64][..], true, Kind::Float)
}

/// One forward pass over a minibatch: `plans` of its B shapes, `repeated` makes the same plans
/// with every shape repeated K times (rows `b·K + k`; called only for a prior whose MSG
/// features depend on the proposals), `shapes` their indices into the set.
pub fn forward(
    classifier: &PartClassifier,
    prior: &FrozenPrior<'_>,
    plans: &PlanBatch,
    repeated: &dyn Fn() -> PlanBatch,
    shapes: &[usize],
    config: &CosegConfig,
    train: bool,
) -> Result<Forward, coseg_prior::PriorError> {
    let p = classifier.forward_t(plans, train)?.softmax(1, Kind::Float);
    Ok(refine_and_score(prior, &p, &plans.xyz, repeated, shapes, config))
}

/// The rest of [`forward`] from the classifier's probabilities `p` (`[B, K, N]`) over the
/// points `xyz` (`[B, 3, N]`) on: each map through the frozen prior, recomposed, and the loss.
/// Fixed labels, scored as one-hot `p`, get the loss the optimisation would give them
/// ([`crate::labeling_loss`]).
pub fn refine_and_score(
    prior: &FrozenPrior<'_>,
    p: &Tensor,
    xyz: &Tensor,
    repeated: &dyn Fn() -> PlanBatch,
    shapes: &[usize],
    config: &CosegConfig,
) -> Forward {
    let (b, k, n) = (p.size()[0], config.k as i64, p.size()[2]);
    let proposals = match config.loss.sharpen {
        Some(s) => sharpen(p, s.threshold, s.power),
        None => p.shallow_clone(),
    };
    // Every proposal map through the frozen prior, in one batch of B·K.
    let repeat = |per_shape: &[Tensor]| {
        let rows: Vec<Tensor> = shapes.iter().map(|&s| per_shape[s].shallow_clone()).collect();
        Tensor::stack(&rows, 0).unsqueeze(1).expand([b, k, -1, n], false).reshape([b * k, -1, n])
    };
    let shape_features = repeat(prior.shape_features);
    let indicators = proposals.reshape([b * k, n]);
    let out = match prior.msg_features {
        Some(msg) => prior.network.forward_with_features(&indicators, &shape_features, repeat(msg), false),
        None => prior.network.forward_with_shape(&repeated(), &indicators, &shape_features, false),
    };
    let refined = if config.ablation.prior {
        let refined = out.log_probs.select(1, 1).exp().view([b, k, n]);
        match config.loss.presence {
            Some(share) => scaled_by_presence(&refined, &proposals, share),
            None => refined,
        }
    } else {
        proposals.shallow_clone()
    };
    let parts = match config.loss.recompose {
        Recompose::L1 => &refined / (refined.sum_dim_intlist(&[1i64][..], true, Kind::Float) + 1e-8),
        Recompose::Softmax => {
            let r = refined.clamp(1e-6, 1.0 - 1e-6);
            let odds: Tensor = &r / (1.0 - &r);
            odds.log().softmax(1, Kind::Float)
        }
    };
    let features = match config.ablation.descriptor {
        Descriptor::Msg => out.msg_features,
        Descriptor::Shape => shape_features,
    };
    let descriptors = part_descriptors(&features, &parts, config.loss.pooling);
    let descriptors = match config.loss.place {
        Some(weight) => with_place(&descriptors, xyz, &parts, weight),
        None => descriptors,
    };
    let labels: Vec<Tensor> = (0..k).map(|i| descriptors.select(1, i)).collect(); // each [B, C]
    let ranks: Vec<Tensor> = labels.iter().map(|m| rank_of(m, config.loss.rank)).collect();
    let max_rank = Tensor::stack(&ranks, 0).max();
    let used = match config.loss.pairs {
        LabelPairs::All => vec![true; labels.len()],
        LabelPairs::Used => used_labels(&parts),
    };
    let pair_ranks: Vec<Tensor> = contrasted_pairs(&used)
        .into_iter()
        .map(|(i, j)| rank_of(&Tensor::cat(&[&labels[i], &labels[j]], 0), config.loss.rank))
        .collect();
    // Empty only for K < 2, which no preset allows; `stack` must not see an empty list.
    let min_pair_rank = if pair_ranks.is_empty() { max_rank.zeros_like() } else { Tensor::stack(&pair_ranks, 0).min() };
    let group = if config.ablation.contrastive { 1.0 + &max_rank - &min_pair_rank } else { 1.0 + &max_rank };
    let confidence = (-p.amax(&[1i64][..], false).mean(Kind::Float)).exp() * config.loss.confidence;
    let unclaimed: Tensor = 1.0 - refined.amax(&[1i64][..], false);
    let completeness = unclaimed.mean(Kind::Float) * config.loss.completeness;
    let unclaimed = unclaimed.mean_dim(&[1i64][..], false, Kind::Float);
    let loss = &group + &confidence + &completeness;
    let value = |t: &Tensor| t.double_value(&[]);
    let terms = LossTerms {
        total: value(&loss),
        group: value(&group),
        max_rank: value(&max_rank),
        min_pair_rank: value(&min_pair_rank),
        confidence: value(&confidence),
        completeness: value(&completeness),
    };
    Forward { loss, terms, parts, unclaimed }
}

/// Part descriptors `[B, K, C]`: per shape and label, the point features `[B·K, C, N]` pooled
/// under the label's recomposed map `parts` (`[B, K, N]`), by the max of the part-weighted
/// features (the paper's) or their part-weighted mean. A max over a label's points grows toward
/// every channel's maximum as the label takes in more kinds of surface, so a label that is a
/// union of unlike pieces (a chair's legs with the lower half of its back) has rows alike
/// across shapes, that is, low rank; a mean moves with what the label holds.
fn part_descriptors(features: &Tensor, parts: &Tensor, pooling: Pooling) -> Tensor {
    let (b, k, n) = (parts.size()[0], parts.size()[1], parts.size()[2]);
    let c = features.size()[1];
    let weighted = features.view([b, k, c, n]) * parts.unsqueeze(2);
    match pooling {
        Pooling::Max => weighted.amax(&[3i64][..], false),
        Pooling::Mean => {
            weighted.sum_dim_intlist(&[3i64][..], false, Kind::Float)
                / (parts.sum_dim_intlist(&[2i64][..], true, Kind::Float) + 1e-6)
        }
    }
}

/// `descriptors` (`[B, K, C]`) with six columns more per row: the part's centroid and spread
/// per axis under its map `parts` (`[B, K, N]`) over the points `xyz` (`[B, 3, N]`), scaled by
/// `weight` times the rows' mean norm (held fixed: the columns must not pull the features'
/// scale) and by `min(1, m / USED_LABEL_SHARE)`, m the part's share of the shape: the centroid
/// of a nearly empty map is still a point, and an absent label's row must stay near zero as
/// its pooled features do, or a shape lacking a part would pay for it.
fn with_place(descriptors: &Tensor, xyz: &Tensor, parts: &Tensor, weight: f64) -> Tensor {
    let n = parts.size()[2] as f64;
    let points = xyz.transpose(1, 2); // [B, N, 3]
    let mass = parts.sum_dim_intlist(&[2i64][..], true, Kind::Float); // [B, K, 1]
    let mean = parts.matmul(&points) / (&mass + 1e-6);
    let second = parts.matmul(&points.square()) / (&mass + 1e-6);
    let spread = (second - mean.square()).clamp_min(1e-8).sqrt();
    let presence = (&mass / (n * USED_LABEL_SHARE)).clamp_max(1.0);
    let scale = descriptors.detach().norm_scalaropt_dim(2, &[2i64][..], false).mean(Kind::Float) * weight;
    let place = Tensor::cat(&[mean, spread], 2) * presence * scale;
    Tensor::cat(&[descriptors, &place], 2)
}

/// `refined` (`[B, K, N]`) with each shape's label k scaled by `min(1, m / share)`, m the
/// label's mean over the shape's points in `proposals`: a label under `share` of a shape is
/// refined as much less than a part as it holds less of the shape ([`crate::config::LossConfig::presence`]).
fn scaled_by_presence(refined: &Tensor, proposals: &Tensor, share: f64) -> Tensor {
    let mass = proposals.mean_dim(&[2i64][..], true, Kind::Float); // [B, K, 1]
    refined * (mass / share).clamp_max(1.0)
}

/// The label pairs the contrastive term compares: every two used labels. While fewer than
/// two are used, every pair: with none to contrast a set in one label gets no reward for
/// splitting, and stays collapsed (the Labeled PSB chairs at K = 4 did, from epoch 15 of 30;
/// bench/README.md).
fn contrasted_pairs(used: &[bool]) -> Vec<(usize, usize)> {
    let every_pair = used.iter().filter(|u| **u).count() < 2;
    let mut pairs = Vec::new();
    for i in 0..used.len() {
        for j in i + 1..used.len() {
            if every_pair || (used[i] && used[j]) {
                pairs.push((i, j));
            }
        }
    }
    pairs
}

/// For each label, whether it wins at least [`USED_LABEL_SHARE`] of some shape's points in
/// `parts` (`[B, K, N]`).
fn used_labels(parts: &Tensor) -> Vec<bool> {
    let k = parts.size()[1];
    let winners = parts.detach().argmax(1, false); // [B, N]
    (0..k)
        .map(|label| {
            let share = winners.eq(label).to_kind(Kind::Float).mean_dim(&[1i64][..], false, Kind::Float);
            share.max().double_value(&[]) >= USED_LABEL_SHARE
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_parts_place_is_its_centroid_and_spread_and_an_absent_labels_is_zero() {
        // One shape of 4 points on the x axis at 0, 2, 4, 6; label 0 holds the first two,
        // label 1 the last two, label 2 nothing. Descriptors of norm 1 and 3 (mean 2, which
        // weight 0.5 makes a scale of 1).
        let xyz = Tensor::from_slice(&[0.0f32, 2.0, 4.0, 6.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]).view([1, 3, 4]);
        let parts =
            Tensor::from_slice(&[1.0f32, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0]).view([1, 3, 4]);
        let descriptors = Tensor::from_slice(&[1.0f32, 0.0, 3.0, 0.0, 2.0, 0.0]).view([1, 3, 2]);
        let out = with_place(&descriptors, &xyz, &parts, 0.5);
        assert_eq!(out.size(), vec![1, 3, 8]);
        let row = |k: i64| Vec::<f32>::try_from(out.get(0).get(k)).unwrap();
        let near = |a: &[f32], b: &[f32]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-3);
        // Centroid x 1 (5), spread x 1 (the points ±1 from it), the others 0.
        assert!(near(&row(0), &[1.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0]), "{:?}", row(0));
        assert!(near(&row(1), &[3.0, 0.0, 5.0, 0.0, 0.0, 1.0, 0.0, 0.0]), "{:?}", row(1));
        assert!(near(&row(2)[2..], &[0.0; 6]), "{:?}", row(2));
    }

    #[test]
    fn rank_is_near_zero_for_consistent_descriptors_and_high_for_distinct_ones() {
        // Three shapes whose label descriptors are multiples of one vector: rank one.
        let v = Tensor::from_slice(&[1.0f32, 2.0, 0.5, -1.0]);
        let same = Tensor::stack(&[&v * 1.0, &v * 2.0, &v * 0.5], 0);
        assert!(rank_of(&same, Rank::Ratio).double_value(&[]) < 1e-5);
        assert!(rank_of(&same, Rank::Sigma2).double_value(&[]) < 1e-5);
        let w = Tensor::from_slice(&[0.0f32, 1.0, -2.0, 1.0]);
        let mixed = Tensor::cat(&[same, Tensor::stack(&[&w * 1.0, &w * 1.5], 0)], 0);
        assert!(rank_of(&mixed, Rank::Ratio).double_value(&[]) > 0.3);
    }

    #[test]
    fn the_rank_is_computed_apart_from_the_hosts_kernels() {
        // σ2 of a 16 × 134 matrix (a minibatch's descriptors of one label) is the f64
        // computation's, rounded once: not libtorch's SVD, whose bits depend on MKL's path.
        let m = (Tensor::arange(16 * 134, (Kind::Float, coseg_nn::tch::Device::Cpu)) * 0.013).sin().view([16, 134]);
        let values: Vec<f64> = Vec::<f32>::try_from(m.view([-1])).unwrap().into_iter().map(f64::from).collect();
        let pairs = coseg_nn::top_singular_pairs(&values, 16, 134, 2);
        assert_eq!(rank_of(&m, Rank::Sigma2).double_value(&[]), f64::from(pairs[1].value as f32));
        let ratio = (pairs[1].value as f32) / (pairs[0].value as f32 + 1e-8);
        assert_eq!(rank_of(&m, Rank::Ratio).double_value(&[]), f64::from(ratio));
    }

    #[test]
    fn sharpening_keeps_a_distribution_and_favours_the_winner() {
        let p = Tensor::from_slice(&[0.5f32, 0.3, 0.2]).view([1, 3, 1]);
        let s: Vec<f32> = Vec::try_from(sharpen(&p, 0.26, 8.0).flatten(0, -1)).unwrap();
        assert!((s.iter().sum::<f32>() - 1.0).abs() < 1e-5);
        // 0.5⁸ : 0.3⁸ : (0.2 is under the threshold) → about 0.983 : 0.017 : 0.0003.
        assert!(s[0] > 0.98 && s[1] < 0.02 && s[2] < 1e-3, "{s:?}");
    }

    #[test]
    fn a_label_under_the_presence_share_of_a_shape_is_refined_down_in_proportion() {
        // One shape of 100 points, K = 3: label 0 proposed on 90 points, label 1 on 9, label 2
        // on 1; the prior answers 0.8 everywhere for every label (as a prior blind to the
        // indicator's mass does for an all-but-empty map).
        let mut p = vec![0.0f32; 3 * 100];
        for n in 0..100 {
            let label = match n {
                0..90 => 0,
                90..99 => 1,
                _ => 2,
            };
            p[label * 100 + n] = 1.0;
        }
        let proposals = Tensor::from_slice(&p).view([1, 3, 100]);
        let refined = Tensor::full([1, 3, 100], 0.8, (Kind::Float, coseg_nn::tch::Device::Cpu));
        let scaled = scaled_by_presence(&refined, &proposals, 0.05);
        let at = |k: i64| scaled.double_value(&[0, k, 0]);
        // 90% and 9% are over 5%: unchanged; 1% is a fifth of it: 0.8 / 5.
        assert!((at(0) - 0.8).abs() < 1e-6 && (at(1) - 0.8).abs() < 1e-6, "{} {}", at(0), at(1));
        assert!((at(2) - 0.16).abs() < 1e-6, "{}", at(2));
        // An absent label (an all-zero one-hot map) gets nothing.
        let absent = scaled_by_presence(&refined, &proposals.zeros_like(), 0.05);
        assert_eq!(absent.abs().sum(Kind::Float).double_value(&[]), 0.0);
    }

    #[test]
    fn a_union_of_unlike_pieces_is_low_rank_under_max_pooling_and_not_under_the_mean() {
        // Three shapes of 10 points, K = 2, two channels: points 0..5 are "bars" (feature
        // (1, 0)), points 5..10 "panels" (0, 1). Label 0 holds all the bars and as many panel
        // points as the shape's number (1, 2, 3): a union of unlike pieces in other
        // proportions per shape; label 1 the rest.
        let (b, k, n) = (3i64, 2i64, 10i64);
        let mut f = vec![0.0f32; (b * k * 2 * n) as usize];
        let mut parts = vec![0.0f32; (b * k * n) as usize];
        for shape in 0..b {
            for label in 0..k {
                for point in 0..n {
                    let channel = if point < 5 { 0 } else { 1 };
                    f[(((shape * k + label) * 2 + channel) * n + point) as usize] = 1.0;
                    let in_zero = point < 5 + shape + 1;
                    let on = if label == 0 { in_zero } else { !in_zero };
                    parts[((shape * k + label) * n + point) as usize] = if on { 1.0 } else { 0.0 };
                }
            }
        }
        let features = Tensor::from_slice(&f).view([b * k, 2, n]);
        let parts = Tensor::from_slice(&parts).view([b, k, n]);
        let max = part_descriptors(&features, &parts, Pooling::Max);
        let mean = part_descriptors(&features, &parts, Pooling::Mean);
        // Max: every shape's label 0 is (1, 1), rank 0. Mean: (5, s + 1) / (6 + s), unlike rows.
        let label0 = |d: &Tensor| rank_of(&d.select(1, 0), Rank::Ratio).double_value(&[]);
        assert!(label0(&max) < 1e-5, "{}", label0(&max));
        assert!(label0(&mean) > 0.05, "{}", label0(&mean));
        let row: Vec<f32> = Vec::try_from(mean.select(0, 1).select(0, 0)).unwrap();
        assert!((row[0] - 5.0 / 7.0).abs() < 1e-5 && (row[1] - 2.0 / 7.0).abs() < 1e-5, "{row:?}");
        // The max keeps the part-weighted features' max, as before the option existed.
        let weighted = features.view([b, k, 2, n]) * parts.unsqueeze(2);
        assert_eq!(max, weighted.amax(&[3i64][..], false));
    }

    #[test]
    fn used_labels_are_contrasted_and_every_pair_while_fewer_than_two_are_used() {
        assert_eq!(contrasted_pairs(&[true, false, true, true]), vec![(0, 2), (0, 3), (2, 3)]);
        assert_eq!(contrasted_pairs(&[false, true, false]), vec![(0, 1), (0, 2), (1, 2)]);
        assert_eq!(contrasted_pairs(&[false, false]), vec![(0, 1)]);
    }

    #[test]
    fn a_label_is_used_when_it_wins_its_share_of_some_shape() {
        // Two shapes of 100 points, K = 3: label 0 wins the first shape but for `wins` points
        // that label 2 takes; label 1 wins the whole second shape.
        let parts = |wins: usize| {
            let mut p = vec![0.1f32; 2 * 3 * 100];
            for n in 0..100 {
                p[if n < 100 - wins { n } else { 200 + n }] = 0.8;
                p[300 + 100 + n] = 0.8;
            }
            Tensor::from_slice(&p).view([2, 3, 100])
        };
        assert_eq!(used_labels(&parts(0)), vec![true, true, false]);
        // 2% of one shape's points is under USED_LABEL_SHARE (2.5%); 3% is over it.
        assert_eq!(used_labels(&parts(2)), vec![true, true, false]);
        assert_eq!(used_labels(&parts(3)), vec![true, true, true]);
    }
}
