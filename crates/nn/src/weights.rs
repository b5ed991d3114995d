//! Copying stored weights into a network, all or nothing.
use std::collections::HashMap;

use tch::{Tensor, nn};

/// Why stored weights do not fit a network's variables.
#[derive(Debug, thiserror::Error)]
pub enum WeightMismatch {
    #[error("no weights for '{name}'")]
    Missing { name: String },
    #[error("'{name}' has shape {stored:?}, the network needs {needed:?}")]
    Shape { name: String, stored: Vec<i64>, needed: Vec<i64> },
    #[error("weights '{name}' belong to no layer")]
    Extra { name: String },
    #[error("not a weights archive: {0}")]
    NotAnArchive(tch::TchError),
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
}

/// Copies the weights of a libtorch archive (`VarStore::save_to_stream`'s bytes) into `vs`,
/// all or nothing, as [`load_exact`].
pub fn load_archive_exact(vs: &nn::VarStore, archive: &[u8]) -> Result<(), WeightMismatch> {
    let stored: HashMap<String, Tensor> =
        Tensor::load_multi_from_stream_with_device(std::io::Cursor::new(archive), vs.device())
            .map_err(WeightMismatch::NotAnArchive)?
            .into_iter()
            .collect();
    load_exact(vs, &stored)
}

/// Copies `stored` (variable name → tensor) into `vs`. Every variable must be there with its
/// shape and no stored tensor may be left over; nothing is copied otherwise, so weights made
/// for another network are refused, not half-loaded.
pub fn load_exact(vs: &nn::VarStore, stored: &HashMap<String, Tensor>) -> Result<(), WeightMismatch> {
    let variables = vs.variables();
    for (name, var) in &variables {
        let saved = stored.get(name).ok_or_else(|| WeightMismatch::Missing { name: name.clone() })?;
        if saved.size() != var.size() {
            return Err(WeightMismatch::Shape { name: name.clone(), stored: saved.size(), needed: var.size() });
        }
    }
    if let Some(extra) = stored.keys().find(|name| !variables.contains_key(*name)) {
        return Err(WeightMismatch::Extra { name: extra.clone() });
    }
    tch::no_grad(|| {
        for (name, var) in &variables {
            if let Some(saved) = stored.get(name) {
                var.shallow_clone().f_copy_(saved)?;
            }
        }
        Ok::<(), tch::TchError>(())
    })?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Device, Kind};

    #[test]
    fn weights_are_copied_only_when_they_fit_exactly() {
        let vs = nn::VarStore::new(Device::Cpu);
        let _layer = nn::linear(vs.root() / "fc", 3, 2, Default::default());
        let good: HashMap<String, Tensor> = HashMap::from([
            ("fc.weight".to_string(), Tensor::ones([2, 3], (Kind::Float, Device::Cpu))),
            ("fc.bias".to_string(), Tensor::zeros([2], (Kind::Float, Device::Cpu))),
        ]);
        load_exact(&vs, &good).unwrap();
        assert_eq!(vs.variables()["fc.weight"].sum(Kind::Float).double_value(&[]), 6.0);

        let mut wide = good.iter().map(|(k, v)| (k.clone(), v.shallow_clone())).collect::<HashMap<_, _>>();
        wide.insert("fc.weight".into(), Tensor::zeros([4, 3], (Kind::Float, Device::Cpu)));
        assert!(matches!(load_exact(&vs, &wide), Err(WeightMismatch::Shape { needed, .. }) if needed == vec![2, 3]));
        let mut extra = good.iter().map(|(k, v)| (k.clone(), v.shallow_clone())).collect::<HashMap<_, _>>();
        extra.insert("other.weight".into(), Tensor::zeros([1], (Kind::Float, Device::Cpu)));
        assert!(matches!(load_exact(&vs, &extra), Err(WeightMismatch::Extra { name }) if name == "other.weight"));
        let missing = HashMap::from([("fc.bias".to_string(), Tensor::zeros([2], (Kind::Float, Device::Cpu)))]);
        assert!(matches!(load_exact(&vs, &missing), Err(WeightMismatch::Missing { name }) if name == "fc.weight"));
        // Refused loads copied nothing.
        assert_eq!(vs.variables()["fc.weight"].sum(Kind::Float).double_value(&[]), 6.0);
    }
}
