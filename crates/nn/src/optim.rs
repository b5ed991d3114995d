//! Adam as `torch.optim.Adam` computes it, with moments that can be checkpointed: tch's
//! optimiser keeps them out of reach, and a resumed training must continue the same
//! trajectory as an uninterrupted one.
use tch::{Tensor, nn};

const BETA1: f64 = 0.9;
const BETA2: f64 = 0.999;
const EPSILON: f64 = 1e-8;

pub struct Adam {
    learning_rate: f64,
    steps: i64,
    /// (name, variable, first moment, second moment) of every trainable variable, by name.
    state: Vec<(String, Tensor, Tensor, Tensor)>,
}

impl std::fmt::Debug for Adam {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Adam").field("learning_rate", &self.learning_rate).field("steps", &self.steps).finish()
    }
}

impl Adam {
    /// Optimises every trainable variable of `vs`.
    pub fn new(vs: &nn::VarStore, learning_rate: f64) -> Self {
        let mut state: Vec<(String, Tensor, Tensor, Tensor)> = vs
            .variables()
            .into_iter()
            .filter(|(_, v)| v.requires_grad())
            .map(|(name, v)| {
                let (m, s) = (v.zeros_like(), v.zeros_like());
                (name, v, m, s)
            })
            .collect();
        state.sort_by(|a, b| a.0.cmp(&b.0));
        Self { learning_rate, steps: 0, state }
    }

    pub fn steps(&self) -> i64 {
        self.steps
    }

    pub fn zero_grad(&mut self) {
        for (_, v, _, _) in &self.state {
            let mut g = v.grad();
            if g.defined() {
                let _ = g.detach_();
                let _ = g.zero_();
            }
        }
    }

    pub fn step(&mut self) {
        self.steps += 1;
        let t = self.steps as f64;
        let (c1, c2) = (1.0 - BETA1.powf(t), 1.0 - BETA2.powf(t));
        tch::no_grad(|| {
            for (_, v, m, s) in &mut self.state {
                let g = v.grad();
                if !g.defined() {
                    continue;
                }
                let _ = m.g_mul_scalar_(BETA1).g_add_(&(&g * (1.0 - BETA1)));
                let _ = s.g_mul_scalar_(BETA2).g_add_(&(&g * &g * (1.0 - BETA2)));
                let update = (&*m / c1) / ((&*s / c2).sqrt() + EPSILON) * self.learning_rate;
                let _ = v.g_sub_(&update);
            }
        });
    }

    /// The moments as named tensors (`m/<variable>`, `v/<variable>`), copies.
    pub fn state(&self) -> Vec<(String, Tensor)> {
        self.state
            .iter()
            .flat_map(|(name, _, m, s)| [(format!("m/{name}"), m.copy()), (format!("v/{name}"), s.copy())])
            .collect()
    }

    /// Restores the moments saved by `state` and the step count; `Err(name)` names the first
    /// moment `get` does not have.
    pub fn restore<'a>(&mut self, steps: i64, get: impl Fn(&str) -> Option<&'a Tensor>) -> Result<(), String> {
        self.steps = steps;
        tch::no_grad(|| {
            for (name, _, m, s) in &mut self.state {
                for (prefix, target) in [("m/", &mut *m), ("v/", &mut *s)] {
                    let key = format!("{prefix}{name}");
                    let stored = get(&key).ok_or_else(|| key.clone())?;
                    target.f_copy_(stored).map_err(|e| format!("{key}: {e}"))?;
                }
            }
            Ok(())
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Device, Kind};

    #[test]
    fn matches_the_adam_update_rule_and_restores() {
        let vs = nn::VarStore::new(Device::Cpu);
        let x = vs.root().var("x", &[1], nn::Init::Const(1.0));
        let mut adam = Adam::new(&vs, 0.1);
        for _ in 0..2 {
            adam.zero_grad();
            (&x * &x).sum(Kind::Float).backward();
            adam.step();
        }
        // Step 1: g = 2, update = lr · sign = 0.1 → 0.9. Step 2: g = 1.8; m̂, v̂ bias-corrected.
        let (m, v) = (0.9 * 0.2 + 0.1 * 1.8, 0.999 * 0.004 + 0.001 * 3.24);
        let expected = 0.9 - 0.1 * (m / (1.0 - 0.81)) / ((v / (1.0 - 0.998001f64)).sqrt() + 1e-8);
        assert!((x.double_value(&[0]) - expected).abs() < 1e-6, "{} vs {expected}", x.double_value(&[0]));
        let saved = adam.state();
        let mut other = Adam::new(&vs, 0.1);
        other.restore(2, |k| saved.iter().find(|(n, _)| n == k).map(|(_, t)| t)).unwrap();
        assert_eq!(other.steps(), 2);
        assert!(other.restore(2, |_| None).unwrap_err().starts_with("m/x"));
    }
}
