//! Fresh encoder weights for training from scratch, as torchvision and PyTorch initialise
//! LeRobot's encoder: ResNet convolutions Kaiming-normal (fan-out, ReLU gain), GroupNorm γ = 1,
//! β = 0, the keypoint conv and the output Linear PyTorch's default U(±1/√fan-in).

use rand::Rng;
use rand_distr::{Distribution, Normal};

use super::config::POS_GRID;
use super::softmax::pos_grid;
use super::{EncoderConfig, RgbEncoder, VisionError};

impl RgbEncoder {
    /// An encoder with fresh weights drawn from `rng`.
    pub fn random(cfg: &EncoderConfig, rng: &mut impl Rng) -> Result<Self, VisionError> {
        cfg.validate()?;
        let mut values = Vec::new();
        for (name, shape) in cfg.param_specs() {
            let n: usize = shape.iter().product();
            let v = if name == POS_GRID {
                let (h, w) = cfg.final_map();
                pos_grid(h, w)
            } else if name.starts_with("backbone.") && shape.len() == 4 {
                // Kaiming normal, mode fan_out: std = √(2 / (C_out · k · k)).
                let fan_out = (shape[0] * shape[2] * shape[3]) as f64;
                let normal = Normal::new(0.0, (2.0 / fan_out).sqrt())
                    .map_err(|e| VisionError::Config(e.to_string()))?;
                (0..n).map(|_| normal.sample(rng) as f32).collect()
            } else if name.starts_with("backbone.") {
                let one = name.ends_with(".weight");
                vec![if one { 1.0 } else { 0.0 }; n]
            } else {
                // pool.nets.* and out.*: fan-in of the layer (bias shares its weight's).
                let fan_in = match name.as_str() {
                    "pool.nets.weight" | "pool.nets.bias" => cfg.widths[3],
                    _ => cfg.feature_dim(),
                };
                let bound = 1.0 / (fan_in as f32).sqrt();
                (0..n).map(|_| rng.random_range(-bound..bound)).collect()
            };
            values.push(v);
        }
        Self::from_values(cfg, values)
    }
}
