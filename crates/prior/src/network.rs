//! The part prior network (AdaCoSeg Fig. 3), built from a preset. The MSG encoder sees the
//! shape, and the noisy indicator as a feature channel unless the preset says `[msg]
//! indicator = false` (the authors' code). Its per-point features, averaged over the
//! foreground, are the part's descriptor, which is concatenated with every point's
//! whole-shape feature (SSG or MRG) and classified as foreground or background.
use coseg_geometry::derive_seed;
use coseg_nn::pointnet::{FeaturePropagation, GroupAll, Interpolation, SetAbstraction, SharedMlp};
use coseg_nn::seeded_dropout;
use coseg_nn::tch::{Device, Kind, Tensor, nn};

use crate::{GroupingPlan, PriorConfig, ShapeEncoder};

/// The grouping plans of a batch of shapes as tensors, built once per batch composition.
#[derive(Debug)]
pub struct PlanBatch {
    pub xyz: Tensor,
    msg_centroids: Tensor,
    msg_neighbors: Vec<Tensor>,
    msg_interpolation: (Tensor, Tensor, i64),
    /// Per shape-encoder level: centroid positions, neighbours, raw neighbours (MRG).
    levels: Vec<(Option<Tensor>, Option<Tensor>, Option<Tensor>)>,
    /// Per level: interpolation of level i+1 onto level i, `None` = broadcast.
    propagation: Vec<Option<(Tensor, Tensor, i64)>>,
    pub batch: i64,
    pub points: i64,
}

fn indices(rows: Vec<&[u32]>, device: Device) -> Tensor {
    let b = rows.len() as i64;
    let flat: Vec<i64> = rows.iter().flat_map(|r| r.iter().map(|&i| i64::from(i))).collect();
    Tensor::from_slice(&flat).view([b, -1]).to_device(device)
}

fn positions(rows: Vec<&[[f32; 3]]>, device: Device) -> Tensor {
    let b = rows.len() as i64;
    let flat: Vec<f32> = rows.iter().flat_map(|r| r.iter().flatten().copied()).collect();
    // [B, N, 3] → [B, 3, N]
    Tensor::from_slice(&flat).view([b, -1, 3]).transpose(1, 2).contiguous().to_device(device)
}

fn weights(rows: Vec<&[f32]>, device: Device) -> Tensor {
    let b = rows.len() as i64;
    let flat: Vec<f32> = rows.iter().flat_map(|r| r.iter().copied()).collect();
    Tensor::from_slice(&flat).view([b, -1]).to_device(device)
}

impl PlanBatch {
    /// A second handle on every tensor of this batch (no copy), for an encoder on another
    /// thread (`ShapeEncoderNet::sharing_parameters`).
    pub fn sharing(&self) -> Self {
        let share = |t: &Option<Tensor>| t.as_ref().map(Tensor::shallow_clone);
        let (indices, weights, k) = &self.msg_interpolation;
        Self {
            xyz: self.xyz.shallow_clone(),
            msg_centroids: self.msg_centroids.shallow_clone(),
            msg_neighbors: self.msg_neighbors.iter().map(Tensor::shallow_clone).collect(),
            msg_interpolation: (indices.shallow_clone(), weights.shallow_clone(), *k),
            levels: self.levels.iter().map(|(c, n, r)| (share(c), share(n), share(r))).collect(),
            propagation: self
                .propagation
                .iter()
                .map(|p| p.as_ref().map(|(i, w, k)| (i.shallow_clone(), w.shallow_clone(), *k)))
                .collect(),
            batch: self.batch,
            points: self.points,
        }
    }

    /// The batch whose row j is shape `rows[j]` of `shapes` (rows may repeat a shape).
    pub fn for_shapes(
        shapes: &[coseg_store::ShapeRecord],
        plans: &[GroupingPlan],
        rows: &[usize],
        device: Device,
    ) -> Self {
        let points: Vec<&[[f32; 3]]> = rows.iter().map(|&i| &shapes[i].points[..]).collect();
        let batch_plans: Vec<&GroupingPlan> = rows.iter().map(|&i| &plans[i]).collect();
        Self::new(&points, &batch_plans, device)
    }

    /// The points of the shapes `rows` of `shapes` (`[B, 3, N]`), as `xyz` of
    /// [`PlanBatch::for_shapes`] has them, without the plans' tensors.
    pub fn points_of(shapes: &[coseg_store::ShapeRecord], rows: &[usize], device: Device) -> Tensor {
        positions(rows.iter().map(|&i| &shapes[i].points[..]).collect(), device)
    }

    /// Stacks the plans (and points) of shapes made with the same preset.
    pub fn new(points: &[&[[f32; 3]]], plans: &[&GroupingPlan], device: Device) -> Self {
        let msg_neighbors = (0..plans[0].msg.neighbors.len())
            .map(|s| indices(plans.iter().map(|p| &p.msg.neighbors[s][..]).collect(), device))
            .collect();
        let k = plans[0].msg_propagation.k as i64;
        let msg_interpolation = (
            indices(plans.iter().map(|p| &p.msg_propagation.indices[..]).collect(), device),
            weights(plans.iter().map(|p| &p.msg_propagation.weights[..]).collect(), device),
            k,
        );
        let levels = (0..plans[0].shape_levels.len())
            .map(|l| {
                let first = &plans[0].shape_levels[l];
                if first.positions.is_empty() {
                    return (None, None, None);
                }
                (
                    Some(positions(plans.iter().map(|p| &p.shape_levels[l].positions[..]).collect(), device)),
                    Some(indices(plans.iter().map(|p| &p.shape_levels[l].neighbors[0][..]).collect(), device)),
                    first.raw_neighbors.as_ref().map(|_| {
                        indices(
                            plans.iter().map(|p| p.shape_levels[l].raw_neighbors.as_deref().unwrap_or(&[])).collect(),
                            device,
                        )
                    }),
                )
            })
            .collect();
        let propagation = (0..plans[0].shape_propagation.len())
            .map(|l| {
                plans[0].shape_propagation[l].as_ref().map(|first| {
                    let rows: Vec<(&[u32], &[f32])> = plans
                        .iter()
                        .filter_map(|p| p.shape_propagation[l].as_ref().map(|x| (&x.indices[..], &x.weights[..])))
                        .collect();
                    (
                        indices(rows.iter().map(|r| r.0).collect(), device),
                        weights(rows.iter().map(|r| r.1).collect(), device),
                        first.k as i64,
                    )
                })
            })
            .collect();
        Self {
            xyz: positions(points.to_vec(), device),
            msg_centroids: positions(plans.iter().map(|p| &p.msg.positions[..]).collect(), device),
            msg_neighbors,
            msg_interpolation,
            levels,
            propagation,
            batch: plans.len() as i64,
            points: points[0].len() as i64,
        }
    }
}

#[derive(Debug)]
enum LevelBlock {
    Sa { recursive: SetAbstraction, raw: Option<SetAbstraction> },
    All { recursive: GroupAll, raw: Option<GroupAll> },
}

/// What one forward pass gives.
#[derive(Debug)]
pub struct PriorOutput {
    /// `[B, 2, N]` log-probabilities of background / foreground.
    pub log_probs: Tensor,
    /// `[B, C, N]` the MSG per-point features (co-segmentation pools part descriptors from them).
    pub msg_features: Tensor,
}

/// The MSG encoder and its propagation back to every point: the prior's first encoder,
/// whose features the part descriptor averages.
#[derive(Debug)]
struct MsgEncoder {
    abstraction: SetAbstraction,
    propagation: FeaturePropagation,
}

impl MsgEncoder {
    /// `[B, C, N]` per-point features; `mask` `[B, 1, N]` is the encoder's feature channel
    /// when it sees the indicator.
    fn forward_t(&self, plans: &PlanBatch, mask: Option<&Tensor>, train: bool) -> Tensor {
        let coarse = self.abstraction.forward_t(&plans.xyz, mask, &plans.msg_centroids, &plans.msg_neighbors, train);
        let (indices, weights, k) = &plans.msg_interpolation;
        self.propagation.forward_t(
            &coarse,
            Interpolation::Weighted { indices, weights, k: *k },
            plans.points,
            None,
            train,
        )
    }

    fn fold_batch_norm(&mut self) {
        self.abstraction.fold_batch_norm();
        self.propagation.fold_batch_norm();
    }
}

/// The part prior network, every size from a `PriorConfig`.
#[derive(Debug)]
pub struct PartPrior {
    msg: MsgEncoder,
    shape: ShapeEncoderNet,
    head: SharedMlp,
    dropout: f64,
    /// The dropout masks' seed and how many masks were drawn from it (`seed_dropout`).
    dropout_draws: std::cell::Cell<(u64, u64)>,
    classifier: nn::Conv2D,
    point_features: bool,
    /// `[msg] indicator`: whether the MSG encoder takes the indicator as a channel.
    msg_sees_indicator: bool,
}

/// The whole-shape encoder (SSG or MRG PointNet++ down to a group-all level and back to
/// every point): the prior's second encoder, and the co-segmentation classifier's backbone.
#[derive(Debug)]
pub struct ShapeEncoderNet {
    levels: Vec<LevelBlock>,
    fps: Vec<FeaturePropagation>,
    shape_out: SharedMlp,
    /// Per-point feature width.
    pub out: i64,
}

impl ShapeEncoderNet {
    pub fn new(vs: &nn::Path, config: &PriorConfig) -> Self {
        let mrg = config.shape_encoder.is_mrg();
        let mut levels = Vec::new();
        let mut channels = Vec::new(); // output channels per level
        let mut input = 0i64;
        for (i, level) in config.shape_encoder.levels().iter().enumerate() {
            let path = vs / format!("shape_sa{i}");
            let raw_widths = level.raw_mlp.as_deref().filter(|_| mrg);
            let (block, out) = match level.centroids {
                Some(_) => {
                    let recursive =
                        SetAbstraction::new(&(&path / "recursive"), input, &[(level.samples, level.mlp.clone())]);
                    let raw =
                        raw_widths.map(|w| SetAbstraction::new(&(&path / "raw"), 0, &[(level.samples, w.to_vec())]));
                    let out = recursive.out + raw.as_ref().map_or(0, |r| r.out);
                    (LevelBlock::Sa { recursive, raw }, out)
                }
                None => {
                    let recursive = GroupAll::new(&(&path / "recursive"), input, &level.mlp);
                    let raw = raw_widths.map(|w| GroupAll::new(&(&path / "raw"), 0, w));
                    let out = recursive.out + raw.as_ref().map_or(0, |r| r.out);
                    (LevelBlock::All { recursive, raw }, out)
                }
            };
            levels.push(block);
            channels.push(out);
            input = out;
        }
        // Propagation from the coarsest level back to the points: FP j takes level L-1-j's
        // (propagated) features plus the skip features of the level below it.
        let mut fps = Vec::new();
        let mut coarse = *channels.last().unwrap_or(&0);
        let count = channels.len();
        for (j, widths) in config.shape_encoder.propagation().iter().enumerate() {
            let target = count - 1 - j; // level whose features are the skip (0 = the points)
            let skip = if target == 0 { 0 } else { channels[target - 1] };
            let fp = FeaturePropagation::new(&(vs / format!("shape_fp{j}")), coarse + skip, widths);
            coarse = fp.out;
            fps.push(fp);
        }
        let shape_width = match &config.shape_encoder {
            ShapeEncoder::Ssg { out, .. } | ShapeEncoder::Mrg { out, .. } => *out,
        };
        let shape_out = SharedMlp::new(&(vs / "shape_out"), coarse, &[shape_width]);
        Self { levels, fps, out: shape_out.out, shape_out }
    }

    /// `[B, out, N]` per-point features of the batch's shapes; an internal error when the
    /// plans were made for another preset (one level grouped where this net samples).
    pub fn forward_t(&self, plans: &PlanBatch, train: bool) -> Result<Tensor, crate::PriorError> {
        let mut xyz = vec![plans.xyz.shallow_clone()];
        let mut features: Vec<Option<Tensor>> = vec![None];
        for (block, (centroids, neighbors, raw)) in self.levels.iter().zip(&plans.levels) {
            let prev_xyz = xyz.last().map(Tensor::shallow_clone).unwrap_or_else(|| plans.xyz.shallow_clone());
            let prev_f = features.last().and_then(|f| f.as_ref().map(Tensor::shallow_clone));
            let out = match (block, centroids, neighbors) {
                (LevelBlock::Sa { recursive, raw: raw_block }, Some(c), Some(nb)) => {
                    let mut out = recursive.forward_t(&prev_xyz, prev_f.as_ref(), c, std::slice::from_ref(nb), train);
                    if let (Some(rb), Some(ri)) = (raw_block, raw) {
                        let raw_out = rb.forward_t(&plans.xyz, None, c, std::slice::from_ref(ri), train);
                        out = Tensor::cat(&[out, raw_out], 1);
                    }
                    xyz.push(c.shallow_clone());
                    out
                }
                (LevelBlock::All { recursive, raw: raw_block }, _, _) => {
                    let mut out = recursive.forward_t(&prev_xyz, prev_f.as_ref(), train);
                    if let Some(rb) = raw_block {
                        out = Tensor::cat(&[out, rb.forward_t(&plans.xyz, None, train)], 1);
                    }
                    out
                }
                // A plan made for another preset: the preset check in `GroupingPlan` should
                // prevent it, so reaching here is a bug (zeros would hide it as bad labels).
                _ => {
                    return Err(crate::PriorError::Internal(format!(
                        "level {} of the shape encoder samples centroids, but its grouping plan has none: \
                         the plans were made for another preset",
                        features.len() - 1
                    )));
                }
            };
            features.push(Some(out));
        }
        // Back from the coarsest level to the points.
        let count = self.levels.len();
        let mut coarse =
            features[count].as_ref().map(Tensor::shallow_clone).unwrap_or_else(|| plans.xyz.shallow_clone());
        for (j, fp) in self.fps.iter().enumerate() {
            let target = count - 1 - j;
            let fine_count = if target == 0 { plans.points } else { xyz[target].size()[2] };
            let skip = if target == 0 { None } else { features[target].as_ref() };
            let interpolation = match &plans.propagation[target] {
                Some((idx, w, k)) => Interpolation::Weighted { indices: idx, weights: w, k: *k },
                None => Interpolation::Broadcast,
            };
            coarse = fp.forward_t(&coarse, interpolation, fine_count, skip, train);
        }
        Ok(self.shape_out.forward_t(&coarse.unsqueeze(-1), train).squeeze_dim(-1))
    }

    /// A second handle on this encoder's parameters and batch-norm statistics, to train it
    /// on another thread (`SharedMlp::sharing_parameters`).
    pub fn sharing_parameters(&self) -> Self {
        let levels = self
            .levels
            .iter()
            .map(|level| match level {
                LevelBlock::Sa { recursive, raw } => LevelBlock::Sa {
                    recursive: recursive.sharing_parameters(),
                    raw: raw.as_ref().map(SetAbstraction::sharing_parameters),
                },
                LevelBlock::All { recursive, raw } => LevelBlock::All {
                    recursive: recursive.sharing_parameters(),
                    raw: raw.as_ref().map(GroupAll::sharing_parameters),
                },
            })
            .collect();
        Self {
            levels,
            fps: self.fps.iter().map(FeaturePropagation::sharing_parameters).collect(),
            shape_out: self.shape_out.sharing_parameters(),
            out: self.out,
        }
    }

    /// Folds every batch norm into its convolution for eval-mode forwards
    /// (`SharedMlp::fold_batch_norm`).
    pub fn fold_batch_norm(&mut self) {
        for level in &mut self.levels {
            match level {
                LevelBlock::Sa { recursive, raw } => {
                    recursive.fold_batch_norm();
                    raw.iter_mut().for_each(SetAbstraction::fold_batch_norm);
                }
                LevelBlock::All { recursive, raw } => {
                    recursive.fold_batch_norm();
                    raw.iter_mut().for_each(GroupAll::fold_batch_norm);
                }
            }
        }
        self.fps.iter_mut().for_each(FeaturePropagation::fold_batch_norm);
        self.shape_out.fold_batch_norm();
    }
}

impl PartPrior {
    pub fn new(vs: &nn::Path, config: &PriorConfig) -> Self {
        let scales: Vec<(usize, Vec<usize>)> = config.msg.scales.iter().map(|s| (s.samples, s.mlp.clone())).collect();
        // The MSG encoder's one feature channel is the (noisy) indicator, or none.
        let abstraction = SetAbstraction::new(&(vs / "msg"), i64::from(config.msg.indicator), &scales);
        let propagation = FeaturePropagation::new(&(vs / "msg_fp"), abstraction.out, &config.msg.propagation);
        let msg_out = propagation.out;
        let shape = ShapeEncoderNet::new(vs, config);
        let local = if config.head.point_features { msg_out } else { 0 };
        let head = SharedMlp::new(&(vs / "head"), shape.out + msg_out + local, &config.head.layers);
        let classifier = nn::conv2d(vs / "classifier", head.out, 2, 1, Default::default());
        Self {
            msg: MsgEncoder { abstraction, propagation },
            shape,
            head,
            dropout: config.head.dropout,
            dropout_draws: std::cell::Cell::new((0, 0)),
            classifier,
            point_features: config.head.point_features,
            msg_sees_indicator: config.msg.indicator,
        }
    }

    /// Folds every batch norm into its convolution, for a prior whose weights are final: its
    /// eval-mode forwards (co-segmentation, scoring) then skip a pass over every activation,
    /// forward and backward (`SharedMlp::fold_batch_norm`). Training forwards are unchanged.
    pub fn fold_batch_norm(&mut self) {
        self.msg.fold_batch_norm();
        self.shape.fold_batch_norm();
        self.head.fold_batch_norm();
    }

    /// The whole-shape features `[B, C, N]`: they depend on the shape alone, so a frozen
    /// prior computes them once per shape and passes them to `forward_with_shape`.
    pub fn shape_features(&self, plans: &PlanBatch, train: bool) -> Result<Tensor, crate::PriorError> {
        self.shape.forward_t(plans, train)
    }

    /// The MSG features of the shapes alone, `[B, C, N]`, for a prior whose MSG encoder does
    /// not see the indicator (`[msg] indicator = false`): a frozen prior computes them once
    /// per shape and passes them to `forward_with_features`. `None` when the features depend
    /// on the indicator.
    pub fn shape_msg_features(&self, plans: &PlanBatch, train: bool) -> Option<Tensor> {
        (!self.msg_sees_indicator).then(|| self.msg_features(plans, None, train))
    }

    /// The MSG encoder and its propagation back to every point; `mask` `[B, 1, N]` is its
    /// feature channel when it sees the indicator.
    fn msg_features(&self, plans: &PlanBatch, mask: Option<&Tensor>, train: bool) -> Tensor {
        self.msg.forward_t(plans, mask, train)
    }

    /// The whole-shape encoder, when the MSG encoder too sees the shape alone (`[msg]
    /// indicator = false`): training then runs the two on each batch's distinct shapes apart
    /// from the head (`side_by_side`).
    pub fn shape_encoder_apart(&self) -> Option<&ShapeEncoderNet> {
        (!self.msg_sees_indicator).then_some(&self.shape)
    }

    /// `indicator`: `[B, N]` in [0, 1] (soft or binary).
    pub fn forward_t(
        &self,
        plans: &PlanBatch,
        indicator: &Tensor,
        train: bool,
    ) -> Result<PriorOutput, crate::PriorError> {
        let shape = self.shape.forward_t(plans, train)?;
        Ok(self.forward_with_shape(plans, indicator, &shape, train))
    }

    /// As `forward_t` for a batch whose rows repeat shapes: the whole-shape encoder (and the
    /// MSG encoder, when it does not see the indicator) runs once per distinct shape
    /// (`shapes`, a batch of those) and its features are copied to the rows, `shape_rows[b]`
    /// being row b's index into `shapes`. Gradients from the copies of a shape add up. Batch
    /// norm in those encoders then sees each distinct shape once.
    pub fn forward_shared(
        &self,
        rows: &PlanBatch,
        shapes: &PlanBatch,
        shape_rows: &Tensor,
        indicator: &Tensor,
        train: bool,
    ) -> Result<PriorOutput, crate::PriorError> {
        let shape = self.shape.forward_t(shapes, train)?.index_select(0, shape_rows);
        match self.shape_msg_features(shapes, train) {
            Some(msg) => Ok(self.forward_with_features(indicator, &shape, msg.index_select(0, shape_rows), train)),
            None => Ok(self.forward_with_shape(rows, indicator, &shape, train)),
        }
    }

    /// As `forward_t`, with the whole-shape features `[B, C, N]` given.
    pub fn forward_with_shape(
        &self,
        plans: &PlanBatch,
        indicator: &Tensor,
        shape: &Tensor,
        train: bool,
    ) -> PriorOutput {
        let (b, n) = (plans.batch, plans.points);
        let mask = indicator.view([b, 1, n]).to_kind(Kind::Float);
        let msg_features = self.msg_features(plans, self.msg_sees_indicator.then_some(&mask), train);
        // One mask for both uses: two views of `indicator` would sum its gradient in another
        // order, and a co-segmentation with an unchanged preset would no longer repeat its
        // earlier runs to the bit (the 22 COSEG chairs' seed 0 drifted from 0.1192 to 0.0995).
        self.head_forward(&mask, shape, msg_features, train)
    }

    /// The head of `forward_with_shape`, with the MSG features `[B, C, N]` given too (those of
    /// `shape_msg_features` for a prior whose MSG encoder does not see the indicator).
    pub fn forward_with_features(
        &self,
        indicator: &Tensor,
        shape: &Tensor,
        msg_features: Tensor,
        train: bool,
    ) -> PriorOutput {
        let (b, n) = (msg_features.size()[0], msg_features.size()[2]);
        self.head_forward(&indicator.view([b, 1, n]).to_kind(Kind::Float), shape, msg_features, train)
    }

    /// The foreground average of the MSG features under `mask` (`[B, 1, N]`), beside every
    /// point's whole-shape feature, classified.
    fn head_forward(&self, mask: &Tensor, shape: &Tensor, msg_features: Tensor, train: bool) -> PriorOutput {
        let (b, c, n) = (msg_features.size()[0], msg_features.size()[1], msg_features.size()[2]);
        // Foreground average of the MSG features: the part's descriptor, tiled over points.
        let weight_sum = mask.sum_dim_intlist(&[2i64][..], true, Kind::Float).clamp_min(1e-6);
        let descriptor = (&msg_features * mask).sum_dim_intlist(&[2i64][..], true, Kind::Float) / weight_sum;
        let tiled = descriptor.expand([b, c, n], false);
        let x = if self.point_features {
            Tensor::cat(&[shape.shallow_clone(), tiled, msg_features.shallow_clone()], 1)
        } else {
            Tensor::cat(&[shape.shallow_clone(), tiled], 1)
        };
        let mut hidden = self.head.forward_t(&x.unsqueeze(-1), train);
        if train {
            let (seed, drawn) = self.dropout_draws.get();
            self.dropout_draws.set((seed, drawn + 1));
            hidden = seeded_dropout(&hidden, self.dropout, derive_seed(seed, &format!("dropout-{drawn}")));
        }
        let log_probs = hidden.apply(&self.classifier).squeeze_dim(-1).log_softmax(1, Kind::Float);
        PriorOutput { log_probs, msg_features }
    }
}

impl PartPrior {
    /// Restarts the dropout masks of training forwards from `seed`. They come from this
    /// network's own seeded draws, not libtorch's process-wide generator, so priors trained at
    /// once on a job's workers are each reproducible.
    pub fn seed_dropout(&self, seed: u64) {
        self.dropout_draws.set((seed, 0));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::noise::{corrupt, iou};
    use coseg_geometry::SeededRng;
    use coseg_nn::tch;

    fn preset(name: &str) -> PriorConfig {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../configs/{name}.toml"));
        PriorConfig::from_file(&path).unwrap()
    }

    /// Points on a unit sphere; the "part" is the cap y > 0.4.
    fn sphere(n: usize, seed: u64) -> (Vec<[f32; 3]>, Vec<bool>) {
        let mut rng = SeededRng::new(seed);
        let points: Vec<[f32; 3]> = (0..n)
            .map(|_| {
                loop {
                    let p = [0, 1, 2].map(|_| rng.range_f64(-1.0, 1.0) as f32);
                    let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
                    if r > 0.1 && r <= 1.0 {
                        break p.map(|c| c / r);
                    }
                }
            })
            .collect();
        let part = points.iter().map(|p| p[1] > 0.4).collect();
        (points, part)
    }

    #[test]
    fn every_preset_builds_and_gives_per_point_outputs() {
        for name in ["prior-authors", "prior-paper", "prior-fast", "prior-fast-local"] {
            let config = preset(name);
            let vs = nn::VarStore::new(Device::Cpu);
            let prior = PartPrior::new(&vs.root(), &config);
            let shapes: Vec<(Vec<[f32; 3]>, Vec<bool>)> = (0..2).map(|s| sphere(config.points, s)).collect();
            let plans: Vec<GroupingPlan> =
                shapes.iter().map(|(p, _)| GroupingPlan::compute(p, &config).unwrap()).collect();
            let batch = PlanBatch::new(
                &shapes.iter().map(|(p, _)| &p[..]).collect::<Vec<_>>(),
                &plans.iter().collect::<Vec<_>>(),
                Device::Cpu,
            );
            let indicator = Tensor::ones([2, config.points as i64], (Kind::Float, Device::Cpu));
            let out = prior.forward_t(&batch, &indicator, false).unwrap();
            assert_eq!(out.log_probs.size(), vec![2, 2, config.points as i64], "{name}");
            assert_eq!(out.msg_features.size()[1], *config.msg.propagation.last().unwrap() as i64, "{name}");
        }
    }

    #[test]
    fn a_shape_encoded_once_for_repeated_rows_gives_what_each_row_would() {
        // Rows 0, 2 and 3 are shape 0, row 1 is shape 1; each row has its own indicator.
        let config = preset("prior-fast-local");
        let vs = nn::VarStore::new(Device::Cpu);
        let prior = PartPrior::new(&vs.root(), &config);
        let shapes: Vec<(Vec<[f32; 3]>, Vec<bool>)> = (0..2).map(|s| sphere(config.points, 20 + s)).collect();
        let plans: Vec<GroupingPlan> = shapes.iter().map(|(p, _)| GroupingPlan::compute(p, &config).unwrap()).collect();
        let stack = |rows: &[usize]| {
            PlanBatch::new(
                &rows.iter().map(|&r| &shapes[r].0[..]).collect::<Vec<_>>(),
                &rows.iter().map(|&r| &plans[r]).collect::<Vec<_>>(),
                Device::Cpu,
            )
        };
        let rows = stack(&[0, 1, 0, 0]);
        let distinct = stack(&[0, 1]);
        let shape_rows = Tensor::from_slice(&[0i64, 1, 0, 0]);
        let indicator = Tensor::rand([4, config.points as i64], (Kind::Float, Device::Cpu));
        let each = prior.forward_t(&rows, &indicator, false).unwrap();
        let shared = prior.forward_shared(&rows, &distinct, &shape_rows, &indicator, false).unwrap();
        let gap = (&each.log_probs - &shared.log_probs).abs().max().double_value(&[]);
        assert!(gap < 1e-5, "largest difference {gap}");
        // In training, the gradient of a shared encoding is the sum over its rows.
        let loss =
            prior.forward_shared(&rows, &distinct, &shape_rows, &indicator, true).unwrap().log_probs.mean(Kind::Float);
        loss.backward();
        let grads: f64 =
            vs.trainable_variables().iter().map(|v| v.grad().abs().sum(Kind::Double).double_value(&[])).sum();
        assert!(grads.is_finite() && grads > 0.0);
    }

    #[test]
    fn an_msg_encoder_without_the_indicator_gives_features_of_the_shape_alone() {
        let mut config = preset("prior-fast-local");
        config.msg.indicator = false;
        let vs = nn::VarStore::new(Device::Cpu);
        let prior = PartPrior::new(&vs.root(), &config);
        coseg_nn::seeded_init(&vs, 4);
        let (mut points, part) = sphere(config.points, 40);
        // The cap pressed flat: on a sphere every neighbourhood looks alike, so the cap's and
        // the rest's foreground averages were about equal and the answers differed by 2e-5.
        for (p, &in_cap) in points.iter_mut().zip(&part) {
            if in_cap {
                p[1] = 0.4 + (p[1] - 0.4) * 0.1;
            }
        }
        let plan = GroupingPlan::compute(&points, &config).unwrap();
        let rows = PlanBatch::new(&[&points[..], &points[..]], &[&plan, &plan], Device::Cpu);
        let one = PlanBatch::new(&[&points[..]], &[&plan], Device::Cpu);
        // Row 0: the cap; row 1: everything but the cap.
        let cap: Vec<f32> = part.iter().map(|&c| f32::from(u8::from(c))).collect();
        let rest: Vec<f32> = cap.iter().map(|c| 1.0 - c).collect();
        let indicator = Tensor::from_slice(&[cap, rest].concat()).view([2, config.points as i64]);
        let out = prior.forward_t(&rows, &indicator, false).unwrap();
        let features_gap = (out.msg_features.get(0) - out.msg_features.get(1)).abs().max().double_value(&[]);
        assert!(features_gap < 1e-6, "the two indicators' MSG features differ by {features_gap}");
        let msg = prior.shape_msg_features(&one, false).expect("computed once per shape");
        let shape = prior.shape_features(&one, false).unwrap().expand([2, -1, -1], false);
        let given = prior.forward_with_features(&indicator, &shape, msg.expand([2, -1, -1], false), false);
        let gap = (&given.log_probs - &out.log_probs).abs().max().double_value(&[]);
        assert!(gap < 1e-5, "precomputed features change the output by {gap}");
        // The indicator still decides the answer, through the foreground average. An untrained
        // head answers nearly alike whatever it is given (2e-5 apart on the sphere, 4e-5 with
        // the cap flat; 1e-4 held on one host and not on the next), so the check is that the
        // answers differ beyond float noise (the precomputed-features gap above: under 1e-6).
        let answers_gap = (out.log_probs.get(0) - out.log_probs.get(1)).abs().max().double_value(&[]);
        assert!(
            answers_gap > 10.0 * gap.max(1e-7),
            "the cap and the rest answer alike (gap {answers_gap}, noise {gap})"
        );
        // A prior whose MSG encoder sees the indicator has no such features.
        config.msg.indicator = true;
        let seeing = PartPrior::new(&nn::VarStore::new(Device::Cpu).root(), &config);
        assert!(seeing.shape_msg_features(&one, false).is_none());
    }

    #[test]
    fn folded_batch_norms_give_the_eval_forward_they_replace() {
        let config = preset("prior-paper-fast");
        let vs = nn::VarStore::new(Device::Cpu);
        let mut prior = PartPrior::new(&vs.root(), &config);
        coseg_nn::seeded_init(&vs, 4);
        let shapes: Vec<(Vec<[f32; 3]>, Vec<bool>)> = (0..2).map(|s| sphere(config.points, 30 + s)).collect();
        let plans: Vec<GroupingPlan> = shapes.iter().map(|(p, _)| GroupingPlan::compute(p, &config).unwrap()).collect();
        let batch = PlanBatch::new(
            &shapes.iter().map(|(p, _)| &p[..]).collect::<Vec<_>>(),
            &plans.iter().collect::<Vec<_>>(),
            Device::Cpu,
        );
        let indicator = Tensor::rand([2, config.points as i64], (Kind::Float, Device::Cpu));
        // Running statistics and affine maps away from their initial 0, 1, 1, 0.
        coseg_nn::tch::no_grad(|| {
            for _ in 0..3 {
                let _ = prior.forward_t(&batch, &indicator, true).unwrap();
            }
            for (name, t) in vs.variables() {
                if name.contains(".bn") {
                    let _ = t.shallow_clone().g_add_(&(Tensor::rand_like(&t) * 0.5));
                }
            }
        });
        let before = coseg_nn::tch::no_grad(|| prior.forward_t(&batch, &indicator, false).unwrap());
        prior.fold_batch_norm();
        let after = coseg_nn::tch::no_grad(|| prior.forward_t(&batch, &indicator, false).unwrap());
        let gap = |a: &Tensor, b: &Tensor| (a - b).abs().max().double_value(&[]);
        let scale = before.msg_features.abs().max().double_value(&[]);
        assert!(gap(&before.log_probs, &after.log_probs) < 1e-4, "{}", gap(&before.log_probs, &after.log_probs));
        assert!(gap(&before.msg_features, &after.msg_features) < 1e-5 * scale.max(1.0));
        // Training forwards still normalise by the batch.
        let train = coseg_nn::tch::no_grad(|| prior.forward_t(&batch, &indicator, true).unwrap());
        assert!(gap(&train.msg_features, &after.msg_features) > 1e-3);
    }

    /// A tiny preset so that a real training run fits in a unit test.
    const TINY: &str = include_str!("../tests/fixtures/prior-tiny.toml");

    #[test]
    fn training_forwards_draw_their_dropout_from_the_network_seed_not_from_torch() {
        assert!(TINY.contains("dropout = 0.0"));
        let config = PriorConfig::from_toml_str(&TINY.replace("dropout = 0.0", "dropout = 0.5"), "tiny.toml").unwrap();
        let vs = nn::VarStore::new(Device::Cpu);
        let prior = PartPrior::new(&vs.root(), &config);
        let (points, part) = sphere(config.points, 3);
        let plan = GroupingPlan::compute(&points, &config).unwrap();
        let batch = PlanBatch::new(&[&points[..]], &[&plan], Device::Cpu);
        let indicator = Tensor::from_slice(&part.iter().map(|&b| f32::from(u8::from(b))).collect::<Vec<_>>())
            .view([1, config.points as i64]);
        // Another worker's training reseeding libtorch between the two forwards changes nothing.
        let run = |torch_seed: i64, seed: u64| {
            prior.seed_dropout(seed);
            tch::manual_seed(torch_seed);
            Vec::<f32>::try_from(prior.forward_t(&batch, &indicator, true).unwrap().log_probs.flatten(0, -1)).unwrap()
        };
        let a = run(1, 9);
        assert_eq!(a, run(2, 9));
        assert_ne!(a, run(1, 10), "another seed, other masks");
    }

    #[test]
    fn training_denoises_a_part() {
        tch::manual_seed(0);
        let config = PriorConfig::from_toml_str(TINY, "tiny.toml").unwrap();
        let vs = nn::VarStore::new(Device::Cpu);
        let prior = PartPrior::new(&vs.root(), &config);
        let shapes: Vec<(Vec<[f32; 3]>, Vec<bool>)> = (0..4).map(|s| sphere(config.points, 10 + s)).collect();
        let plans: Vec<GroupingPlan> = shapes.iter().map(|(p, _)| GroupingPlan::compute(p, &config).unwrap()).collect();
        let batch = PlanBatch::new(
            &shapes.iter().map(|(p, _)| &p[..]).collect::<Vec<_>>(),
            &plans.iter().collect::<Vec<_>>(),
            Device::Cpu,
        );
        let n = config.points as i64;
        let clean =
            Tensor::from_slice(&shapes.iter().flat_map(|(_, c)| c.iter().map(|&b| i64::from(b))).collect::<Vec<_>>())
                .view([4, n]);
        let class_weights = Tensor::from_slice(&config.training.class_weights.map(|w| w as f32));
        let mut opt = nn::OptimizerConfig::build(nn::Adam::default(), &vs, 3e-3).unwrap();
        let mut rng = SeededRng::new(5);
        let noisy_batch = |rng: &mut SeededRng| {
            let flat: Vec<f32> = shapes.iter().flat_map(|(_, c)| corrupt(c, &config.training.noise, rng)).collect();
            Tensor::from_slice(&flat).view([4, n])
        };
        let mut first = None;
        let mut last = 0.0;
        for _ in 0..150 {
            let out = prior.forward_t(&batch, &noisy_batch(&mut rng), true).unwrap();
            let loss = out.log_probs.nll_loss_nd::<Tensor>(
                &clean,
                Some(class_weights.shallow_clone()),
                tch::Reduction::Mean,
                -100,
            );
            opt.backward_step(&loss);
            last = loss.double_value(&[]);
            first.get_or_insert(last);
        }
        let first = first.unwrap();
        assert!(last < 0.5 * first, "loss {first} → {last}");
        // On a fresh noisy indicator the prior's output is closer to the clean part.
        let noisy = noisy_batch(&mut rng);
        let out = prior.forward_t(&batch, &noisy, false).unwrap();
        let predicted: Vec<i64> = Vec::try_from(out.log_probs.argmax(1, false).flatten(0, -1)).unwrap();
        let noisy_v: Vec<f32> = Vec::try_from(noisy.flatten(0, -1)).unwrap();
        let clean_v: Vec<bool> = shapes.iter().flat_map(|(_, c)| c.clone()).collect();
        let noisy_iou = iou(&noisy_v.iter().map(|&x| x > 0.5).collect::<Vec<_>>(), &clean_v);
        let denoised_iou = iou(&predicted.iter().map(|&x| x == 1).collect::<Vec<_>>(), &clean_v);
        eprintln!("loss {first:.3} → {last:.3}; noisy IoU {noisy_iou:.3}, denoised {denoised_iou:.3}");
        assert!(denoised_iou > noisy_iou + 0.05, "noisy IoU {noisy_iou:.3}, denoised {denoised_iou:.3}");
    }
}
