//! Weight initialisation from our own seeded generator instead of libtorch's global one:
//! libtorch's generator is shared by every thread of the process, so two networks built at
//! once (parallel workers, parallel tests) would draw each other's numbers.
use coseg_geometry::{SeededRng, derive_seed};
use tch::{Tensor, nn};

/// Re-initialises every weight of two or more dimensions (convolutions, linear layers) and
/// its layer's bias as PyTorch's default does, `U(−1/√fan_in, 1/√fan_in)`, from a generator
/// seeded by `seed` and the variable's name. Batch-norm scales and shifts become 1 and 0, as in
/// PyTorch (tch draws the scales from U(0, 1)).
pub fn seeded_init(vs: &nn::VarStore, seed: u64) {
    let variables = vs.variables();
    let mut names: Vec<&String> = variables.keys().collect();
    names.sort();
    tch::no_grad(|| {
        for name in names {
            let Some(prefix) = name.strip_suffix(".weight") else { continue };
            let weight = &variables[name];
            let size = weight.size();
            let bias_name = format!("{prefix}.bias");
            if variables.contains_key(&format!("{prefix}.running_mean")) {
                let _ = weight.shallow_clone().fill_(1.0);
                if let Some(bias) = variables.get(&bias_name) {
                    let _ = bias.shallow_clone().fill_(0.0);
                }
                continue;
            }
            if size.len() < 2 || size[0] == 0 {
                continue;
            }
            let fan_in = (weight.numel() as i64 / size[0]).max(1);
            let bound = 1.0 / (fan_in as f64).sqrt();
            fill_uniform(weight, bound, derive_seed(seed, name));
            if let Some(bias) = variables.get(&bias_name) {
                fill_uniform(bias, bound, derive_seed(seed, &bias_name));
            }
        }
    });
}

/// Inverted dropout (zero with probability `p`, scale the rest by `1 / (1 − p)`) whose mask
/// comes from `seed`, not from libtorch's process-wide generator: networks trained side by
/// side on the threads of one process (a job's workers) stay reproducible.
pub fn seeded_dropout(x: &Tensor, p: f64, seed: u64) -> Tensor {
    if p <= 0.0 {
        return x.shallow_clone();
    }
    let mut rng = SeededRng::new(seed);
    let scale = (1.0 / (1.0 - p)) as f32;
    let mask: Vec<f32> = (0..x.numel()).map(|_| if rng.chance(p) { 0.0 } else { scale }).collect();
    x * Tensor::from_slice(&mask).view(x.size().as_slice()).to_device(x.device()).to_kind(x.kind())
}

fn fill_uniform(target: &Tensor, bound: f64, seed: u64) {
    let mut rng = SeededRng::new(seed);
    let values: Vec<f32> = (0..target.numel()).map(|_| rng.range_f64(-bound, bound) as f32).collect();
    let source = Tensor::from_slice(&values).view(target.size().as_slice()).to_kind(target.kind());
    target.shallow_clone().copy_(&source);
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Device, Kind};

    #[test]
    fn the_same_seed_gives_the_same_weights_whatever_torch_was_seeded_with() {
        let build = |torch_seed: i64, seed: u64| {
            tch::manual_seed(torch_seed);
            let vs = nn::VarStore::new(Device::Cpu);
            let conv = nn::conv2d(vs.root() / "conv", 4, 8, 1, Default::default());
            let _bn = nn::batch_norm2d(vs.root() / "bn", 8, Default::default());
            seeded_init(&vs, seed);
            let w: Vec<f32> = Vec::try_from(conv.ws.flatten(0, -1).to_kind(Kind::Float)).unwrap();
            let b: Vec<f32> = Vec::try_from(conv.bs.unwrap().flatten(0, -1)).unwrap();
            (w, b, vs.variables()["bn.weight"].sum(Kind::Float).double_value(&[]))
        };
        let (a, b) = (build(1, 7), build(2, 7));
        assert_eq!(a, b);
        assert_ne!(a.0, build(1, 8).0);
        assert!(a.0.iter().all(|w| w.abs() <= 0.5), "fan_in 4 → bound 0.5");
        assert_eq!(a.2, 8.0, "batch norm scales stay 1");
    }

    #[test]
    fn seeded_dropout_depends_on_its_seed_alone() {
        let x = Tensor::ones([4, 1000], (Kind::Float, Device::Cpu));
        let draw = |torch_seed: i64, seed: u64| {
            tch::manual_seed(torch_seed);
            Vec::<f32>::try_from(seeded_dropout(&x, 0.25, seed).flatten(0, -1)).unwrap()
        };
        let a = draw(1, 7);
        assert_eq!(a, draw(2, 7));
        assert_ne!(a, draw(1, 8));
        let dropped = a.iter().filter(|&&v| v == 0.0).count() as f64 / a.len() as f64;
        assert!((dropped - 0.25).abs() < 0.03, "{dropped}");
        assert!(a.iter().all(|&v| v == 0.0 || (v - 4.0 / 3.0).abs() < 1e-6));
    }
}
