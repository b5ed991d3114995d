//! Batch-norm running statistics recomputed for a network's final weights, in one pass.
use tch::{Tensor, nn};

/// The momentum of every batch norm coseg builds (libtorch's default): a training-mode
/// forward moves each running statistic this share of the way to the batch's.
pub const BATCH_NORM_MOMENTUM: f64 = 0.1;

/// The batch-norm configuration of every layer coseg builds.
pub fn batch_norm_config() -> nn::BatchNormConfig {
    nn::BatchNormConfig { momentum: BATCH_NORM_MOMENTUM, ..Default::default() }
}

/// Sets every batch norm's running mean and variance in `vs` to the mean over `batches` of
/// the statistics of each batch, weighted as `forward` says: `forward(i)` runs batch i in
/// training mode (without gradients) and returns its weight (its shape count, say).
///
/// In training mode a layer normalises with its batch's own statistics, never the running
/// ones, so each batch's statistics can be read off alone: zero the running statistics, run
/// the batch, and they hold `BATCH_NORM_MOMENTUM` × the batch's. One forward per batch gives
/// the exact mean, where momentum updates needed about 60 forwards (0.9^60 = 0.2% left of the
/// old statistics), whatever the set's size: for a set of 6 shapes 60 forward passes of the
/// classifier, 30 s of a 40 s co-segmentation on the development host.
pub fn recompute_batch_norm_statistics<E>(
    vs: &nn::VarStore,
    batches: usize,
    mut forward: impl FnMut(usize) -> Result<f64, E>,
) -> Result<(), E> {
    let variables = vs.variables();
    let mut running: Vec<(&String, &Tensor)> = variables
        .iter()
        .filter(|(name, _)| name.ends_with(".running_mean") || name.ends_with(".running_var"))
        .collect();
    running.sort_by(|a, b| a.0.cmp(b.0));
    if running.is_empty() || batches == 0 {
        return Ok(());
    }
    let mut sums: Vec<Tensor> = running.iter().map(|(_, t)| t.zeros_like()).collect();
    let mut total = 0.0;
    for i in 0..batches {
        tch::no_grad(|| {
            for (_, t) in &running {
                let _ = t.shallow_clone().zero_();
            }
        });
        let weight = forward(i)?;
        tch::no_grad(|| {
            for ((_, t), sum) in running.iter().zip(&mut sums) {
                *sum += *t * (weight / BATCH_NORM_MOMENTUM);
            }
        });
        total += weight;
    }
    tch::no_grad(|| {
        for ((_, t), sum) in running.iter().zip(&sums) {
            t.shallow_clone().copy_(&(sum / total.max(f64::MIN_POSITIVE)));
        }
    });
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Device, Kind};

    #[test]
    fn the_running_statistics_become_the_weighted_mean_of_the_batches() {
        let vs = nn::VarStore::new(Device::Cpu);
        let bn = nn::batch_norm1d(vs.root() / "bn", 2, batch_norm_config());
        let batches = [
            Tensor::from_slice(&[1.0f32, 10.0, 3.0, 30.0]).view([2, 2]),
            Tensor::from_slice(&[5.0f32, 50.0, 7.0, 70.0, 9.0, 90.0]).view([3, 2]),
        ];
        recompute_batch_norm_statistics::<std::convert::Infallible>(&vs, 2, |i| {
            let _ = tch::no_grad(|| batches[i].apply_t(&bn, true));
            Ok(batches[i].size()[0] as f64)
        })
        .unwrap();
        // Means 2 and 7 (×10 for the second channel), weights 2 and 3: 5. Unbiased variances
        // 2 and 4: (2·2 + 3·4) / 5 = 3.2.
        let mean: Vec<f32> = Vec::try_from(&bn.running_mean).unwrap();
        let var: Vec<f32> = Vec::try_from(&bn.running_var).unwrap();
        assert!((mean[0] - 5.0).abs() < 1e-5 && (mean[1] - 50.0).abs() < 1e-4, "{mean:?}");
        assert!((var[0] - 3.2).abs() < 1e-5 && (var[1] - 320.0).abs() < 1e-3, "{var:?}");
        // Eval mode now normalises one batch as training mode would have normalised the two.
        let all = Tensor::cat(&batches, 0);
        let eval = all.apply_t(&bn, false).mean_dim(&[0i64][..], false, Kind::Float);
        assert!(eval.abs().max().double_value(&[]) < 1e-3);
    }
}
