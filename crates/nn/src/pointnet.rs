//! PointNet++ building blocks that take their grouping as index tensors computed once per
//! shape (see `coseg_prior::GroupingPlan`), so a forward pass only gathers, convolves and
//! pools: no sampling or neighbour search in the training loop.
//!
//! Layouts: positions `[B, 3, N]`, features `[B, C, N]`, neighbour indices `[B, M·S]`
//! (int64, row-major over centroids then samples), interpolation indices and weights
//! `[B, N·k]`.
use tch::nn;
use tch::{Kind, Tensor};

/// Gathers `features[b, :, idx[b, j]]` into `[B, C, M, S]`.
pub fn gather_groups(features: &Tensor, idx: &Tensor, centroids: i64, samples: i64) -> Tensor {
    let (b, c, _) = features.size3().unwrap_or((1, 1, 1));
    let expanded = idx.unsqueeze(1).expand([b, c, centroids * samples], false);
    features.gather(2, &expanded, false).view([b, c, centroids, samples])
}

/// 1×1 convolutions with batch norm and ReLU, over `[B, C, M, S]`.
#[derive(Debug)]
pub struct SharedMlp {
    layers: Vec<MlpLayer>,
    pub out: i64,
}

/// One convolution and its batch norm, as the tensors of their variables (built by
/// `nn::conv2d` and `nn::batch_norm2d`, so the names and shapes are theirs): unlike tch's
/// modules, the tensors can be handed out again (`sharing_parameters`).
#[derive(Debug)]
struct MlpLayer {
    weight: Tensor,
    bias: Option<Tensor>,
    gamma: Option<Tensor>,
    beta: Option<Tensor>,
    running_mean: Tensor,
    running_var: Tensor,
    /// The convolution's weight and bias with the batch norm's eval-mode affine map folded in
    /// (`fold_batch_norm`), used by eval-mode forwards of a frozen network.
    folded: Option<(Tensor, Tensor)>,
}

impl MlpLayer {
    fn sharing_parameters(&self) -> Self {
        let share = |t: &Option<Tensor>| t.as_ref().map(Tensor::shallow_clone);
        Self {
            weight: self.weight.shallow_clone(),
            bias: share(&self.bias),
            gamma: share(&self.gamma),
            beta: share(&self.beta),
            running_mean: self.running_mean.shallow_clone(),
            running_var: self.running_var.shallow_clone(),
            folded: self.folded.as_ref().map(|(w, b)| (w.shallow_clone(), b.shallow_clone())),
        }
    }

    /// The layer before its ReLU: an eval-mode forward of a frozen network takes the folded
    /// convolution, any other the convolution and its batch norm.
    fn pre_activation(&self, x: &Tensor, train: bool) -> Tensor {
        match (&self.folded, train) {
            (Some((weight, bias)), false) => x.conv2d(weight, Some(bias), [1, 1], [0, 0], [1, 1], 1),
            _ => self.forward_t(x, train),
        }
    }

    /// What `x.apply(&conv).apply_t(&bn, train)` computed with tch's modules, call for call.
    fn forward_t(&self, x: &Tensor, train: bool) -> Tensor {
        let config = crate::batch_norm_config();
        x.conv2d(&self.weight, self.bias.as_ref(), [1, 1], [0, 0], [1, 1], 1).batch_norm(
            self.gamma.as_ref(),
            self.beta.as_ref(),
            Some(&self.running_mean),
            Some(&self.running_var),
            train,
            config.momentum,
            config.eps,
            config.cudnn_enabled,
        )
    }
}

impl SharedMlp {
    pub fn new(vs: &nn::Path, input: i64, widths: &[usize]) -> Self {
        let mut layers = Vec::with_capacity(widths.len());
        let mut c = input;
        for (i, &w) in widths.iter().enumerate() {
            let w = w as i64;
            let conv = nn::conv2d(vs / format!("conv{i}"), c, w, 1, Default::default());
            let bn = nn::batch_norm2d(vs / format!("bn{i}"), w, crate::batch_norm_config());
            layers.push(MlpLayer {
                weight: conv.ws,
                bias: conv.bs,
                gamma: bn.ws,
                beta: bn.bs,
                running_mean: bn.running_mean,
                running_var: bn.running_var,
                folded: None,
            });
            c = w;
        }
        Self { layers, out: c }
    }

    /// A second handle on this MLP's parameters and batch-norm statistics, for a forward and
    /// backward on another thread (libtorch tensors are `Send`, not `Sync`): its gradients
    /// and statistic updates land in the same tensors as this one's. Use one of the two at
    /// a time.
    pub fn sharing_parameters(&self) -> Self {
        Self { layers: self.layers.iter().map(MlpLayer::sharing_parameters).collect(), out: self.out }
    }

    pub fn forward_t(&self, x: &Tensor, train: bool) -> Tensor {
        Self::activated(&self.layers, x, train)
    }

    /// `layers` one after the other, each followed by its ReLU.
    fn activated(layers: &[MlpLayer], x: &Tensor, train: bool) -> Tensor {
        layers.iter().fold(x.shallow_clone(), |x, layer| layer.pre_activation(&x, train).relu_())
    }

    /// `forward_t` then the max over `dim` (kept when `keepdim`), with the last layer's ReLU
    /// after the max instead of before. A ReLU is monotone, so the max of the ReLUs is the ReLU
    /// of the max to the bit, and the gradient reaches the same elements: where the max is
    /// positive the ReLU's ties and the max's are the same elements, where it is not neither
    /// order passes any gradient. Forward and backward give the same bits with one ReLU pass
    /// over the pooled tensor instead of the grouped one, a set abstraction's largest (test
    /// `pooling_before_the_last_relu_gives_the_same_bits`). A set abstraction pools its
    /// samples with `max_dim` (`keepdim` false), a group-all its points with `amax` (true), as
    /// they did before.
    pub fn forward_t_max_pooled(&self, x: &Tensor, dim: i64, keepdim: bool, train: bool) -> Tensor {
        let pool = |t: &Tensor| if keepdim { t.amax([dim], true) } else { t.max_dim(dim, false).0 };
        let Some((last, hidden)) = self.layers.split_last() else { return pool(x) };
        // Not in place: `amax`'s backward reads its result.
        pool(&last.pre_activation(&Self::activated(hidden, x, train), train)).relu()
    }

    /// Folds each batch norm's eval-mode map (`(x − mean) / √(var + ε) · γ + β`, per channel)
    /// into its convolution, for a network whose weights no longer change: an eval-mode
    /// forward is then a convolution and a ReLU per layer, one pass less over every
    /// activation forward and backward (the frozen prior of a co-segmentation is bound by
    /// those passes). Training-mode forwards still use the batch norms, and the network's
    /// variables are untouched; weights changed after folding would be ignored in eval mode,
    /// so call it only once they are final.
    pub fn fold_batch_norm(&mut self) {
        let eps = crate::batch_norm_config().eps;
        tch::no_grad(|| {
            for layer in &mut self.layers {
                let (Some(gamma), Some(beta)) = (&layer.gamma, &layer.beta) else { continue };
                let scale = gamma / (&layer.running_var + eps).sqrt();
                let weight = &layer.weight * scale.view([-1, 1, 1, 1]);
                let conv_bias = layer.bias.as_ref().map_or_else(|| scale.zeros_like(), Tensor::shallow_clone);
                let bias = (conv_bias - &layer.running_mean) * &scale + beta;
                layer.folded = Some((weight.detach(), bias.detach()));
            }
        });
    }
}

/// One scale of a set abstraction: group, encode relative positions and features, max-pool.
#[derive(Debug)]
pub struct GroupScale {
    pub samples: i64,
    mlp: SharedMlp,
}

/// Set abstraction with one scale (SSG) or several around the same centroids (MSG).
#[derive(Debug)]
pub struct SetAbstraction {
    scales: Vec<GroupScale>,
    /// Feature channels of the input (0 = positions only).
    pub input: i64,
    pub out: i64,
}

impl SetAbstraction {
    /// `scales`: (samples, MLP widths) per scale; each scale's MLP sees 3 + `input` channels.
    pub fn new(vs: &nn::Path, input: i64, scales: &[(usize, Vec<usize>)]) -> Self {
        let scales: Vec<GroupScale> = scales
            .iter()
            .enumerate()
            .map(|(i, (samples, widths))| GroupScale {
                samples: *samples as i64,
                mlp: SharedMlp::new(&(vs / format!("scale{i}")), 3 + input, widths),
            })
            .collect();
        let out = scales.iter().map(|s| s.mlp.out).sum();
        Self { scales, input, out }
    }

    /// `xyz`: the previous level's positions `[B, 3, N]`; `features`: `[B, C, N]` or none;
    /// `centroids`: `[B, 3, M]`; `neighbors[s]`: `[B, M·S_s]`. Returns `[B, out, M]`.
    pub fn forward_t(
        &self,
        xyz: &Tensor,
        features: Option<&Tensor>,
        centroids: &Tensor,
        neighbors: &[Tensor],
        train: bool,
    ) -> Tensor {
        let m = centroids.size()[2];
        let pooled: Vec<Tensor> = self
            .scales
            .iter()
            .zip(neighbors)
            .map(|(scale, idx)| {
                let rel = gather_groups(xyz, idx, m, scale.samples) - centroids.unsqueeze(-1);
                let grouped = match features {
                    Some(f) => Tensor::cat(&[rel, gather_groups(f, idx, m, scale.samples)], 1),
                    None => rel,
                };
                scale.mlp.forward_t_max_pooled(&grouped, 3, false, train)
            })
            .collect();
        Tensor::cat(&pooled, 1)
    }

    /// `SharedMlp::fold_batch_norm` for every scale.
    pub fn fold_batch_norm(&mut self) {
        self.scales.iter_mut().for_each(|s| s.mlp.fold_batch_norm());
    }

    /// `SharedMlp::sharing_parameters` for every scale.
    pub fn sharing_parameters(&self) -> Self {
        let scales =
            self.scales.iter().map(|s| GroupScale { samples: s.samples, mlp: s.mlp.sharing_parameters() }).collect();
        Self { scales, input: self.input, out: self.out }
    }
}

/// Set abstraction over all points at once: `[B, 3 + C, N]` → `[B, out, 1]`.
#[derive(Debug)]
pub struct GroupAll {
    mlp: SharedMlp,
    pub out: i64,
}

impl GroupAll {
    pub fn new(vs: &nn::Path, input: i64, widths: &[usize]) -> Self {
        let mlp = SharedMlp::new(vs, 3 + input, widths);
        let out = mlp.out;
        Self { mlp, out }
    }

    pub fn forward_t(&self, xyz: &Tensor, features: Option<&Tensor>, train: bool) -> Tensor {
        let x = match features {
            Some(f) => Tensor::cat(&[xyz.shallow_clone(), f.shallow_clone()], 1),
            None => xyz.shallow_clone(),
        };
        self.mlp.forward_t_max_pooled(&x.unsqueeze(-1), 2, true, train).squeeze_dim(-1)
    }

    /// `SharedMlp::fold_batch_norm`.
    pub fn fold_batch_norm(&mut self) {
        self.mlp.fold_batch_norm();
    }

    /// `SharedMlp::sharing_parameters`.
    pub fn sharing_parameters(&self) -> Self {
        Self { mlp: self.mlp.sharing_parameters(), out: self.out }
    }
}

/// Feature propagation: interpolates coarse features onto finer points (inverse distance,
/// k neighbours) or broadcasts a single group-all feature, concatenates the finer level's
/// own features when given, and applies a shared MLP.
#[derive(Debug)]
pub struct FeaturePropagation {
    mlp: SharedMlp,
    pub out: i64,
}

/// How coarse features reach the fine points.
#[derive(Debug)]
pub enum Interpolation<'a> {
    /// `[B, N·k]` indices and weights.
    Weighted { indices: &'a Tensor, weights: &'a Tensor, k: i64 },
    /// The coarse level has one point (group all): copy it to every fine point.
    Broadcast,
}

impl FeaturePropagation {
    pub fn new(vs: &nn::Path, input: i64, widths: &[usize]) -> Self {
        let mlp = SharedMlp::new(vs, input, widths);
        let out = mlp.out;
        Self { mlp, out }
    }

    /// `coarse`: `[B, C2, M]`; `fine_count`: N; `skip`: `[B, C1, N]`. Returns `[B, out, N]`.
    pub fn forward_t(
        &self,
        coarse: &Tensor,
        interpolation: Interpolation<'_>,
        fine_count: i64,
        skip: Option<&Tensor>,
        train: bool,
    ) -> Tensor {
        let (b, c, _) = coarse.size3().unwrap_or((1, 1, 1));
        let interpolated = match interpolation {
            Interpolation::Weighted { indices, weights, k } => (gather_groups(coarse, indices, fine_count, k)
                * weights.view([b, 1, fine_count, k]))
            .sum_dim_intlist(&[3i64][..], false, Kind::Float),
            Interpolation::Broadcast => coarse.expand([b, c, fine_count], false),
        };
        let x = match skip {
            Some(s) => Tensor::cat(&[interpolated, s.shallow_clone()], 1),
            None => interpolated,
        };
        self.mlp.forward_t(&x.unsqueeze(-1), train).squeeze_dim(-1)
    }

    /// `SharedMlp::fold_batch_norm`.
    pub fn fold_batch_norm(&mut self) {
        self.mlp.fold_batch_norm();
    }

    /// `SharedMlp::sharing_parameters`.
    pub fn sharing_parameters(&self) -> Self {
        Self { mlp: self.mlp.sharing_parameters(), out: self.out }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gather_groups_picks_the_indexed_columns() {
        // B = 1, C = 2, N = 4: feature (c, n) = 10c + n.
        let f = Tensor::from_slice(&[0.0f32, 1.0, 2.0, 3.0, 10.0, 11.0, 12.0, 13.0]).view([1, 2, 4]);
        let idx = Tensor::from_slice(&[3i64, 0, 2, 2]).view([1, 4]);
        let g = gather_groups(&f, &idx, 2, 2);
        assert_eq!(g.size(), vec![1, 2, 2, 2]);
        let values: Vec<f32> = Vec::try_from(g.flatten(0, -1)).unwrap();
        assert_eq!(values, vec![3.0, 0.0, 2.0, 2.0, 13.0, 10.0, 12.0, 12.0]);
    }

    #[test]
    fn blocks_have_the_configured_shapes_and_train() {
        tch::manual_seed(0);
        let vs = nn::VarStore::new(tch::Device::Cpu);
        let root = vs.root();
        let (b, n, m) = (2i64, 64i64, 16i64);
        let xyz = Tensor::randn([b, 3, n], (Kind::Float, tch::Device::Cpu));
        let centroids = xyz.narrow(2, 0, m);
        let idx8 = Tensor::randint(n, [b, m * 8], (Kind::Int64, tch::Device::Cpu));
        let idx4 = Tensor::randint(n, [b, m * 4], (Kind::Int64, tch::Device::Cpu));
        let msg = SetAbstraction::new(&(&root / "msg"), 1, &[(4, vec![8, 16]), (8, vec![8, 32])]);
        let indicator = Tensor::ones([b, 1, n], (Kind::Float, tch::Device::Cpu));
        let out = msg.forward_t(&xyz, Some(&indicator), &centroids, &[idx4, idx8], true);
        assert_eq!(out.size(), vec![b, 48, m]);
        let all = GroupAll::new(&(&root / "all"), 48, &[32]);
        let global = all.forward_t(&centroids, Some(&out), true);
        assert_eq!(global.size(), vec![b, 32, 1]);
        let fp_all = FeaturePropagation::new(&(&root / "fp0"), 32 + 48, &[24]);
        let up = fp_all.forward_t(&global, Interpolation::Broadcast, m, Some(&out), true);
        assert_eq!(up.size(), vec![b, 24, m]);
        let idx3 = Tensor::randint(m, [b, n * 3], (Kind::Int64, tch::Device::Cpu));
        let w3 = Tensor::full([b, n * 3], 1.0 / 3.0, (Kind::Float, tch::Device::Cpu));
        let fp = FeaturePropagation::new(&(&root / "fp1"), 24, &[16]);
        let dense = fp.forward_t(&up, Interpolation::Weighted { indices: &idx3, weights: &w3, k: 3 }, n, None, true);
        assert_eq!(dense.size(), vec![b, 16, n]);
        // Gradients reach every block's parameters.
        let mut opt = nn::OptimizerConfig::build(nn::Adam::default(), &vs, 1e-3).unwrap();
        let loss = dense.mean(Kind::Float);
        opt.backward_step(&loss);
        assert!(vs.trainable_variables().iter().all(|v| v.grad().defined()));
    }

    /// The old order, the MLP with every ReLU and then the max, against
    /// `forward_t_max_pooled`: the same output, input gradient and parameter gradients to the
    /// bit, in training mode and with folded batch norms, with ties among the samples (a
    /// ball query pads a sparse neighbourhood with copies of one point) and channels whose
    /// every value the ReLU zeroes. Every random tensor is drawn once, before both orders run,
    /// so that other tests drawing from libtorch's generator meanwhile change nothing.
    #[test]
    fn pooling_before_the_last_relu_gives_the_same_bits() {
        let _held = crate::tests::libtorch_threads_held();
        let bits = |t: &Tensor| -> Vec<u32> {
            Vec::<f32>::try_from(t.flatten(0, -1)).unwrap().iter().map(|v| v.to_bits()).collect()
        };
        for (dim, keepdim) in [(3i64, false), (2, true)] {
            for folded in [false, true] {
                let vs = nn::VarStore::new(tch::Device::Cpu);
                let mut mlp = SharedMlp::new(&vs.root(), 4, &[8, 16]);
                let train = !folded;
                if folded {
                    // Statistics that make some channels negative everywhere.
                    tch::no_grad(|| {
                        for layer in &mlp.layers {
                            let means = Tensor::randn([layer.running_mean.size()[0]], (Kind::Float, tch::Device::Cpu));
                            layer.running_mean.shallow_clone().copy_(&(means * 3.0));
                        }
                    });
                    mlp.fold_batch_norm();
                }
                let distinct = Tensor::randn([2, 4, 3, 3], (Kind::Float, tch::Device::Cpu));
                // The pooled dimension's second half repeats its first: ties in every max.
                let x = Tensor::cat(&[&distinct, &distinct], dim).set_requires_grad(true);
                let mut pooled_size = x.size();
                pooled_size[1] = mlp.out;
                if keepdim {
                    pooled_size[dim as usize] = 1;
                } else {
                    pooled_size.remove(dim as usize);
                }
                let loss_weights = Tensor::randn(&pooled_size[..], (Kind::Float, tch::Device::Cpu));
                let run = |pooled: &dyn Fn() -> Tensor| {
                    for mut grad in vs.trainable_variables().iter().map(Tensor::grad).chain([x.grad()]) {
                        if grad.defined() {
                            let _ = grad.zero_();
                        }
                    }
                    let out = pooled();
                    (&out * &loss_weights).sum(Kind::Float).backward();
                    let mut all = vec![bits(&out), bits(&x.grad())];
                    all.extend(vs.trainable_variables().iter().filter(|v| v.grad().defined()).map(|v| bits(&v.grad())));
                    all
                };
                let before = run(&|| {
                    let y = mlp.forward_t(&x, train);
                    if keepdim { y.amax([dim], true) } else { y.max_dim(dim, false).0 }
                });
                let after = run(&|| mlp.forward_t_max_pooled(&x, dim, keepdim, train));
                assert_eq!(before, after, "dim {dim}, folded {folded}");
                assert!(
                    before[0].contains(&0),
                    "dim {dim}, folded {folded}: some pooled channel is zeroed by the ReLU"
                );
            }
        }
    }
}
