//! Parameter names: the module tree's paths mapped to the LeRobot `DiffusionPolicy` names
//! (`diffusion.unet.down_modules.0.0.conv1.block.0.weight`, …), which are also the names of
//! ipso's own checkpoints.

use burn::module::{Module, ModuleVisitor, Param};
use burn::tensor::Tensor;

/// Prefix of every U-Net tensor in a LeRobot checkpoint.
pub const LEROBOT_PREFIX: &str = "diffusion.unet.";

/// One parameter in torch layout: name, shape and row-major values.
#[derive(Debug, Clone, PartialEq)]
pub struct NamedTensor {
    /// LeRobot name.
    pub name: String,
    /// Shape in torch layout (Linear weights are (out, in)).
    pub shape: Vec<usize>,
    /// Values, row-major in that shape.
    pub data: Vec<f32>,
}

/// Map one path segment of the burn module tree to its LeRobot spelling.
fn segment(s: &str) -> &str {
    match s {
        "step_lin1" => "diffusion_step_encoder.1",
        "step_lin2" => "diffusion_step_encoder.3",
        "down" => "down_modules",
        "mid" => "mid_modules",
        "up" => "up_modules",
        "res1" => "0",
        "res2" => "1",
        "downsample" | "upsample" => "2",
        "conv" => "block.0",
        "norm" => "block.1",
        "cond" => "cond_encoder.1",
        "residual" => "residual_conv",
        "final_block" => "final_conv.0",
        "final_conv" => "final_conv.1",
        "gamma" => "weight",
        "beta" => "bias",
        other => other,
    }
}

/// The LeRobot name of a module path, with the `diffusion.unet.` prefix.
pub fn lerobot_name(path: &[String]) -> String {
    let inner: Vec<&str> = path.iter().map(|s| segment(s)).collect();
    format!("{LEROBOT_PREFIX}{}", inner.join("."))
}

/// True when a parameter is a Linear weight, stored (in, out) by burn and (out, in) by torch.
pub(crate) fn is_linear_weight(path: &[String]) -> bool {
    let n = path.len();
    n >= 2
        && path[n - 1] == "weight"
        && matches!(path[n - 2].as_str(), "step_lin1" | "step_lin2" | "cond")
}

/// Transpose a row-major (r, c) matrix.
pub(crate) fn transpose(data: &[f32], r: usize, c: usize) -> Vec<f32> {
    let mut out = vec![0.0; data.len()];
    for i in 0..r {
        for j in 0..c {
            out[j * r + i] = data[i * c + j];
        }
    }
    out
}

struct Collector {
    path: Vec<String>,
    out: Vec<NamedTensor>,
}

impl ModuleVisitor for Collector {
    fn enter_module(&mut self, name: &str, _container_type: &str) {
        self.path.push(name.to_string());
    }

    fn exit_module(&mut self, _name: &str, _container_type: &str) {
        self.path.pop();
    }

    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let path = &self.path;
        let tensor = param.val();
        let mut shape = tensor.dims().to_vec();
        let mut data: Vec<f32> = tensor
            .to_data()
            .convert::<f32>()
            .try_to_vec()
            .expect("float tensor converts to f32");
        if is_linear_weight(path) {
            data = transpose(&data, shape[0], shape[1]);
            shape.swap(0, 1);
        }
        self.out.push(NamedTensor {
            name: lerobot_name(path),
            shape,
            data,
        });
    }
}

/// Every parameter of a module in torch layout with its LeRobot name, in visiting order.
pub fn named_tensors<M: Module>(module: &M) -> Vec<NamedTensor> {
    let mut c = Collector {
        path: Vec::new(),
        out: Vec::new(),
    };
    module.visit(&mut c);
    c.out
}
