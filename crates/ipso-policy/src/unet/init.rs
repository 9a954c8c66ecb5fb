//! Seeded parameter initialisation with PyTorch's defaults: weights and biases of linear and
//! convolution layers ~ U(-1/√fan_in, 1/√fan_in); GroupNorm scale 1, shift 0.

use burn::module::{Module, ModuleMapper, Param};
use burn::tensor::{Tensor, TensorData};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

struct SeededInit {
    path: Vec<String>,
    rng: ChaCha8Rng,
    /// fan-in of the last weight seen, used by the bias that follows it.
    fan_in: usize,
}

impl ModuleMapper for SeededInit {
    fn enter_module(&mut self, name: &str, _container_type: &str) {
        self.path.push(name.to_string());
    }

    fn exit_module(&mut self, _name: &str, _container_type: &str) {
        self.path.pop();
    }

    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let leaf = self.path.last().map(String::as_str).unwrap_or("");
        if matches!(leaf, "gamma" | "beta") {
            return param;
        }
        let (id, tensor, mapper) = param.consume();
        let dims = tensor.dims();
        let device = tensor.device();
        let require_grad = tensor.is_require_grad();
        if leaf == "weight" {
            self.fan_in = match D {
                // burn's Linear stores (in, out).
                2 => dims[0],
                // Conv1d (out, in, k) and ConvTranspose1d (in, out, k): torch uses dims[1]·k.
                3 => dims[1] * dims[2],
                _ => dims.iter().skip(1).product(),
            };
        }
        let bound = 1.0 / (self.fan_in.max(1) as f32).sqrt();
        let n: usize = dims.iter().product();
        let values: Vec<f32> = (0..n)
            .map(|_| self.rng.random_range(-bound..bound))
            .collect();
        let mut fresh = Tensor::<D>::from_data(TensorData::new(values, dims), &device);
        if require_grad {
            fresh = fresh.require_grad();
        }
        Param::from_mapped_value(id, fresh, mapper)
    }
}

/// Re-draw every weight and bias of `module` from a generator seeded with `seed`.
pub fn reset_parameters<M: Module>(module: M, seed: u64) -> M {
    let mut init = SeededInit {
        path: Vec::new(),
        rng: ChaCha8Rng::seed_from_u64(seed),
        fan_in: 1,
    };
    module.map(&mut init)
}
