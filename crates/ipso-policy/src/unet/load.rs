//! Building a U-Net from named tensors (ipso or LeRobot checkpoints), with every name and
//! shape checked against the config.

use super::model::ConditionalUnet1d;
use super::names::{LEROBOT_PREFIX, is_linear_weight, lerobot_name, transpose};
use crate::config::UnetConfig;
use crate::error::{PolicyError, Result};
use crate::tensors::ShapedData;
use burn::module::{ModuleMapper, Param};
use burn::tensor::{Device, Tensor, TensorData};
use std::collections::{BTreeMap, BTreeSet};

struct Loader<'a> {
    path: Vec<String>,
    tensors: &'a BTreeMap<String, ShapedData>,
    used: BTreeSet<String>,
    error: Option<PolicyError>,
}

impl ModuleMapper for Loader<'_> {
    fn enter_module(&mut self, name: &str, _container_type: &str) {
        self.path.push(name.to_string());
    }

    fn exit_module(&mut self, _name: &str, _container_type: &str) {
        self.path.pop();
    }

    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        if self.error.is_some() {
            return param;
        }
        let name = lerobot_name(&self.path);
        let linear = is_linear_weight(&self.path);
        // Names and shapes are checked before the parameter is initialised: a config's
        // sizes are only trusted once the weights match them (a mistyped width of 10^10 would
        // otherwise allocate its random initial values first).
        let dims: [usize; D] = param.lazy_shape().dims();
        let mut expected = dims.to_vec();
        if linear {
            expected.swap(0, 1);
        }
        let Some((shape, data)) = self.tensors.get(&name) else {
            self.error = Some(PolicyError::MissingTensor(name));
            return param;
        };
        if *shape != expected {
            self.error = Some(PolicyError::ShapeMismatch {
                name,
                expected,
                found: shape.clone(),
            });
            return param;
        }
        let (id, tensor, mapper) = param.consume();
        let values = if linear {
            transpose(data, shape[0], shape[1])
        } else {
            data.clone()
        };
        let mut fresh = Tensor::<D>::from_data(TensorData::new(values, dims), &tensor.device());
        if tensor.is_require_grad() {
            fresh = fresh.require_grad();
        }
        self.used.insert(name);
        Param::from_mapped_value(id, fresh, mapper)
    }
}

/// Build the U-Net of `cfg` on `device` from tensors named as in LeRobot checkpoints.
/// Fails on a missing tensor, a wrong shape, or extra U-Net tensors the config does not use.
pub fn unet_from_tensors(
    cfg: &UnetConfig,
    tensors: &BTreeMap<String, ShapedData>,
    device: &Device,
) -> Result<ConditionalUnet1d> {
    cfg.validate().map_err(PolicyError::Config)?;
    let model = ConditionalUnet1d::new(cfg, device);
    let mut loader = Loader {
        path: Vec::new(),
        tensors,
        used: BTreeSet::new(),
        error: None,
    };
    let model = burn::module::Module::map(model, &mut loader);
    if let Some(e) = loader.error {
        return Err(e);
    }
    let extra: Vec<String> = tensors
        .keys()
        .filter(|k| k.starts_with(LEROBOT_PREFIX) && !loader.used.contains(*k))
        .cloned()
        .collect();
    if !extra.is_empty() {
        return Err(PolicyError::UnexpectedTensors(extra));
    }
    for (name, (_, data)) in tensors.iter().filter(|(k, _)| loader.used.contains(*k)) {
        crate::error::check_finite(&format!("weight `{name}`"), data)?;
    }
    Ok(model)
}
