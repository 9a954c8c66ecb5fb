//! The frozen conditional U-Net1D: its layers and how they are built from named tensors.

use std::path::Path;
use std::sync::Mutex;

use super::FastError;
use super::conv::{Conv, Rows};
use super::gemm::PackedLinear;
use super::norm::GroupNormMish;
use super::weights::{LEROBOT_PREFIX, Loader, Source, read_safetensors, safetensors_get};
use crate::config::UnetConfig;

/// Residual block: Conv1dBlock → FiLM → Conv1dBlock, plus a (1x1 conv) residual.
pub(crate) struct ResBlock {
    pub(crate) conv1: Conv,
    pub(crate) gn1: GroupNormMish,
    pub(crate) conv2: Conv,
    pub(crate) gn2: GroupNormMish,
    /// 1x1 convolution when the block changes width, else identity.
    pub(crate) residual: Option<Conv>,
    /// Offset of this block's FiLM (scale, shift) in a row of the combined FiLM output.
    pub(crate) film_offset: usize,
    /// Output channels.
    pub(crate) c_out: usize,
}

/// Two residual blocks and an optional resampling convolution.
pub(crate) struct Stage {
    pub(crate) blocks: [ResBlock; 2],
    /// Stride-2 conv (down stages) or transposed conv (up stages), absent on the last down stage.
    pub(crate) resample: Option<Conv>,
}

/// Per-thread buffers, reused across calls.
#[derive(Default)]
pub(crate) struct Workspace {
    pub(crate) bufs: [Vec<f32>; 5],
    pub(crate) skips: Vec<Vec<f32>>,
    pub(crate) rows: Rows,
    pub(crate) coef: Vec<f32>,
}

/// Conditional U-Net1D on the CPU, numerically matching LeRobot's `DiffusionConditionalUnet1d`
/// (see `shared/spec/diffusion-policy.md`): inference ([`FastUnet::forward`]) and training
/// gradients ([`FastUnet::loss_and_grads`]).
pub struct FastUnet {
    pub(crate) cfg: UnetConfig,
    /// Step encoder: Linear(d, 4d) → Mish → Linear(4d, d).
    pub(crate) step1: PackedLinear,
    pub(crate) step2: PackedLinear,
    /// All residual blocks' FiLM encoders side by side: Linear(d + cond, Σ 2·C_out).
    pub(crate) film: PackedLinear,
    pub(crate) down: Vec<Stage>,
    pub(crate) mid: Vec<ResBlock>,
    pub(crate) up: Vec<Stage>,
    /// Final Conv1dBlock(d0, d0, k) and Conv1d(d0, A, 1).
    pub(crate) final_conv: Conv,
    pub(crate) final_gn: GroupNormMish,
    pub(crate) final_out: Conv,
    pub(crate) pool: Mutex<Vec<Workspace>>,
}

/// Collects each block's FiLM encoder while the network is built.
struct FilmParts {
    k: usize,
    weights: Vec<(Vec<f32>, Vec<f32>, usize)>,
    width: usize,
}

impl FastUnet {
    /// Build from named f32 tensors with LeRobot's names (`diffusion.unet.…`); `get` returns
    /// (shape, row-major values) or `None` when a tensor is absent.
    pub fn from_tensors(
        cfg: &UnetConfig,
        get: impl Fn(&str) -> Option<(Vec<usize>, Vec<f32>)>,
    ) -> Result<Self, FastError> {
        Self::from_tensors_with_prefix(cfg, LEROBOT_PREFIX, get)
    }

    /// As [`FastUnet::from_tensors`], with the U-Net's tensors under `prefix` instead
    /// (e.g. `""` for bare `down_modules.0.0.…` names).
    pub fn from_tensors_with_prefix(
        cfg: &UnetConfig,
        prefix: &str,
        get: impl Fn(&str) -> Option<(Vec<usize>, Vec<f32>)>,
    ) -> Result<Self, FastError> {
        let mut source = |name: &str, _: &[usize]| Ok(get(name));
        Self::build(cfg, prefix, &mut source)
    }

    /// Load the U-Net from a LeRobot `model.safetensors` (f32 tensors).
    pub fn from_safetensors_file(
        cfg: &UnetConfig,
        path: impl AsRef<Path>,
    ) -> Result<Self, FastError> {
        let path = path.as_ref();
        let bytes = read_safetensors(path)?;
        let st = safetensors::SafeTensors::deserialize(&bytes).map_err(|e| FastError::Format {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let mut source = |name: &str, _: &[usize]| safetensors_get(&st, name);
        Self::build(cfg, LEROBOT_PREFIX, &mut source)
    }

    /// Build from parameter values in burn's visit order and layout
    /// (`ipso_policy::train::param_values` of a `ConditionalUnet1d` for `cfg`): the order of
    /// [`FastUnet::tensor_shapes`], with Linear weights stored (in, out) instead of (out, in).
    pub fn from_param_values(cfg: &UnetConfig, params: &[Vec<f32>]) -> Result<Self, FastError> {
        let mut next = 0usize;
        let mut source = |name: &str, shape: &[usize]| {
            let Some(values) = params.get(next) else {
                return Ok(None);
            };
            next += 1;
            let data = if is_linear_weight(name) && values.len() == shape[0] * shape[1] {
                // burn (in, out) → torch (out, in).
                let (o, i) = (shape[0], shape[1]);
                (0..o * i).map(|q| values[(q % i) * o + q / i]).collect()
            } else {
                values.clone()
            };
            Ok(Some((shape.to_vec(), data)))
        };
        let net = Self::build(cfg, LEROBOT_PREFIX, &mut source)?;
        if next != params.len() {
            return Err(FastError::Config(format!(
                "{} parameter tensors given, the network has {next}",
                params.len()
            )));
        }
        Ok(net)
    }

    /// Names (with [`LEROBOT_PREFIX`]) and shapes of every tensor the network for `cfg` reads.
    pub fn tensor_shapes(cfg: &UnetConfig) -> Result<Vec<(String, Vec<usize>)>, FastError> {
        let mut seen = Vec::new();
        let mut source = |name: &str, shape: &[usize]| {
            seen.push((name.to_string(), shape.to_vec()));
            Ok(Some((shape.to_vec(), vec![0.0; shape.iter().product()])))
        };
        Self::build(cfg, LEROBOT_PREFIX, &mut source)?;
        Ok(seen)
    }

    /// A network with seeded random weights (uniform, ±1/√fan-in; 1-D tensors ±0.1), for
    /// benchmarks and tests.
    pub fn random(cfg: &UnetConfig, seed: u64) -> Result<Self, FastError> {
        let mut state = seed ^ 0x9E37_79B9_7F4A_7C15;
        let mut uniform = move || {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            ((state >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        };
        let mut source = |_: &str, shape: &[usize]| {
            let fan_in: usize = shape[1..].iter().product();
            let bound = if shape.len() > 1 {
                1.0 / (fan_in as f32).sqrt()
            } else {
                0.1
            };
            let n = shape.iter().product();
            Ok(Some((
                shape.to_vec(),
                (0..n).map(|_| bound * uniform()).collect(),
            )))
        };
        Self::build(cfg, LEROBOT_PREFIX, &mut source)
    }

    /// The configuration this network was built for.
    pub fn config(&self) -> &UnetConfig {
        &self.cfg
    }

    fn build<'a>(
        cfg: &UnetConfig,
        prefix: &'a str,
        source: &'a mut Source<'a>,
    ) -> Result<Self, FastError> {
        cfg.validate().map_err(FastError::Config)?;
        if cfg.kernel_size / 2 > super::conv::PAD {
            return Err(FastError::Config(format!(
                "kernel_size {} is larger than the fast path supports ({})",
                cfg.kernel_size,
                2 * super::conv::PAD + 1
            )));
        }
        let mut ld = Loader::new(prefix, source);
        let d = cfg.step_embed_dim;
        let step1 = ld.packed_linear("diffusion_step_encoder.1", 4 * d, d)?;
        let step2 = ld.packed_linear("diffusion_step_encoder.3", d, 4 * d)?;
        let mut film = FilmParts {
            k: cfg.film_dim(),
            weights: Vec::new(),
            width: 0,
        };
        let dims: Vec<usize> = std::iter::once(cfg.action_dim)
            .chain(cfg.down_dims.iter().copied())
            .collect();
        let levels = cfg.down_dims.len();
        let mut down = Vec::with_capacity(levels);
        for i in 0..levels {
            let (c_in, c_out) = (dims[i], dims[i + 1]);
            let name = format!("down_modules.{i}");
            let b0 = res_block(&mut ld, cfg, &mut film, &format!("{name}.0"), c_in, c_out)?;
            let b1 = res_block(&mut ld, cfg, &mut film, &format!("{name}.1"), c_out, c_out)?;
            let resample = if i + 1 < levels {
                Some(ld.conv(&format!("{name}.2"), c_out, c_out, 3, 2, 1)?)
            } else {
                None
            };
            down.push(Stage {
                blocks: [b0, b1],
                resample,
            });
        }
        let last = dims[levels];
        let mut mid = Vec::with_capacity(2);
        for j in 0..2 {
            mid.push(res_block(
                &mut ld,
                cfg,
                &mut film,
                &format!("mid_modules.{j}"),
                last,
                last,
            )?);
        }
        let mut up = Vec::with_capacity(levels - 1);
        for i in 0..levels - 1 {
            let (c_skip, c_out) = (dims[levels - i], dims[levels - i - 1]);
            let name = format!("up_modules.{i}");
            let b0 = res_block(
                &mut ld,
                cfg,
                &mut film,
                &format!("{name}.0"),
                2 * c_skip,
                c_out,
            )?;
            let b1 = res_block(&mut ld, cfg, &mut film, &format!("{name}.1"), c_out, c_out)?;
            let resample = Some(ld.conv_transpose(&format!("{name}.2"), c_out)?);
            up.push(Stage {
                blocks: [b0, b1],
                resample,
            });
        }
        let d0 = dims[1];
        let k = cfg.kernel_size;
        let final_conv = ld.conv("final_conv.0.block.0", d0, d0, k, 1, k / 2)?;
        let final_gn = ld.group_norm("final_conv.0.block.1", cfg.n_groups, d0)?;
        let final_out = ld.conv("final_conv.1", d0, cfg.action_dim, 1, 1, 0)?;
        let FilmParts {
            k: fk,
            weights,
            width,
        } = film;
        let mut cols = Vec::with_capacity(width);
        for (bi, (_, _, n)) in weights.iter().enumerate() {
            cols.extend((0..*n).map(|j| (bi, j)));
        }
        let bias: Vec<f32> = weights
            .iter()
            .flat_map(|(_, b, _)| b.iter().copied())
            .collect();
        let film = PackedLinear::new(
            fk,
            width,
            |p, col| {
                let (bi, j) = cols[col];
                weights[bi].0[j * fk + p]
            },
            &bias,
        );
        Ok(Self {
            cfg: cfg.clone(),
            step1,
            step2,
            film,
            down,
            mid,
            up,
            final_conv,
            final_gn,
            final_out,
            pool: Mutex::new(Vec::new()),
        })
    }
}

/// One residual block `name` (in → out), registering its FiLM encoder.
fn res_block(
    ld: &mut Loader<'_>,
    cfg: &UnetConfig,
    film: &mut FilmParts,
    name: &str,
    c_in: usize,
    c_out: usize,
) -> Result<ResBlock, FastError> {
    let (k, g) = (cfg.kernel_size, cfg.n_groups);
    let conv1 = ld.conv(&format!("{name}.conv1.block.0"), c_in, c_out, k, 1, k / 2)?;
    let gn1 = ld.group_norm(&format!("{name}.conv1.block.1"), g, c_out)?;
    let conv2 = ld.conv(&format!("{name}.conv2.block.0"), c_out, c_out, k, 1, k / 2)?;
    let gn2 = ld.group_norm(&format!("{name}.conv2.block.1"), g, c_out)?;
    let (w, b) = ld.linear(&format!("{name}.cond_encoder.1"), 2 * c_out, film.k)?;
    let film_offset = film.width;
    film.width += 2 * c_out;
    film.weights.push((w, b, 2 * c_out));
    let residual = if c_in != c_out {
        Some(ld.conv(&format!("{name}.residual_conv"), c_in, c_out, 1, 1, 0)?)
    } else {
        None
    };
    Ok(ResBlock {
        conv1,
        gn1,
        conv2,
        gn2,
        residual,
        film_offset,
        c_out,
    })
}

/// Whether tensor `name` is a Linear weight (stored (in, out) by burn, (out, in) by torch).
fn is_linear_weight(name: &str) -> bool {
    [
        "diffusion_step_encoder.1.weight",
        "diffusion_step_encoder.3.weight",
        "cond_encoder.1.weight",
    ]
    .iter()
    .any(|s| name.ends_with(s))
}
