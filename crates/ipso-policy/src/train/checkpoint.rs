//! Resumable checkpoints of a training run: the EMA policy, the raw weights and the
//! optimiser state (an image run's encoder tensors after the U-Net's), and the config they
//! were written with.

use super::trainer::Trainer;
use crate::error::{PolicyError, Result, io_err};
use crate::tensors::{ShapedData, read_tensor_file, write_tensor_file};
use crate::train::config::TrainConfig;
use crate::train::optimizer::OptimState;
use crate::train::params::{param_shapes, set_params};
use crate::unet::NamedTensor;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Name of the optimiser-state file in a checkpoint directory.
const STATE_FILE: &str = "train_state.safetensors";
/// Name of the trainer description in a checkpoint directory.
const TRAINER_FILE: &str = "trainer.json";

/// Version of the checkpoint layout; a checkpoint of another version is refused on resume.
pub const CHECKPOINT_FORMAT: u32 = 2;

/// What `trainer.json` records.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct TrainerRecord {
    format: u32,
    step: usize,
    config: TrainConfig,
}

impl Trainer<'_> {
    /// Write a resumable checkpoint (EMA policy + raw weights + optimiser state) to `dir`,
    /// replacing any previous one atomically.
    pub fn save_checkpoint(&self, dir: &Path) -> Result<()> {
        let tmp = dir.with_extension("tmp");
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp).map_err(io_err(&tmp))?;
        }
        self.ema_policy()?.save(&tmp)?;
        let shapes = self.all_shapes();
        let raw = &self.params;
        let mut tensors = Vec::new();
        for (kind, values) in [
            ("param", raw),
            ("m", &self.state.m),
            ("v", &self.state.v),
            ("ema", &self.state.ema),
        ] {
            for (i, v) in values.iter().enumerate() {
                tensors.push(NamedTensor {
                    name: format!("{kind}.{i:04}"),
                    shape: shapes[i].clone(),
                    data: v.clone(),
                });
            }
        }
        write_tensor_file(&tmp.join(STATE_FILE), &tensors, None)?;
        let record = TrainerRecord {
            format: CHECKPOINT_FORMAT,
            step: self.state.step,
            config: self.cfg.clone(),
        };
        let path = tmp.join(TRAINER_FILE);
        crate::error::write_file(
            &path,
            serde_json::to_string_pretty(&record).expect("serialises"),
        )?;
        // The old checkpoint is moved aside, not deleted, until the new one is in place: a
        // kill in between leaves one whole checkpoint ([`super::run::run_training`] restores
        // an aside one).
        let aside = super::run::aside_dir(dir);
        if dir.exists() {
            if aside.exists() {
                std::fs::remove_dir_all(&aside).map_err(io_err(&aside))?;
            }
            std::fs::rename(dir, &aside).map_err(io_err(dir))?;
        }
        std::fs::rename(&tmp, dir).map_err(io_err(dir))?;
        if aside.exists() {
            std::fs::remove_dir_all(&aside).map_err(io_err(&aside))?;
        }
        Ok(())
    }

    /// Restore weights, optimiser state and step from a checkpoint written by
    /// [`Self::save_checkpoint`] with the same config.
    pub fn load_checkpoint(&mut self, dir: &Path) -> Result<()> {
        let path = dir.join(TRAINER_FILE);
        let text = std::fs::read_to_string(&path).map_err(io_err(&path))?;
        let parse = |e: serde_json::Error| PolicyError::Parse {
            path: path.clone(),
            msg: e.to_string(),
        };
        let value: serde_json::Value = serde_json::from_str(&text).map_err(parse)?;
        let format = value.get("format").and_then(|f| f.as_u64());
        if format != Some(u64::from(CHECKPOINT_FORMAT)) {
            let found = format.map_or("none".to_string(), |f| f.to_string());
            return Err(PolicyError::Config(format!(
                "{}: checkpoint format {found}, but this build reads format {CHECKPOINT_FORMAT}; \
                 it was written by another version of ipso: train into a fresh --out",
                path.display()
            )));
        }
        let record: TrainerRecord = serde_json::from_value(value).map_err(parse)?;
        if !self.cfg.resumes(&record.config) {
            return Err(PolicyError::Config(format!(
                "{}: the checkpoint was written with another training config; resume needs the same one",
                path.display()
            )));
        }
        let tensors = read_tensor_file(&dir.join(STATE_FILE))?;
        let shapes = self.all_shapes();
        let take = |kind: &str| -> Result<Vec<Vec<f32>>> {
            shapes
                .iter()
                .enumerate()
                .map(|(i, s)| {
                    let name = format!("{kind}.{i:04}");
                    let (shape, data): &ShapedData = tensors
                        .get(&name)
                        .ok_or_else(|| PolicyError::MissingTensor(name.clone()))?;
                    if shape != s {
                        return Err(PolicyError::ShapeMismatch {
                            name,
                            expected: s.clone(),
                            found: shape.clone(),
                        });
                    }
                    Ok(data.clone())
                })
                .collect()
        };
        let raw = take("param")?;
        self.state = OptimState {
            m: take("m")?,
            v: take("v")?,
            ema: take("ema")?,
            step: record.step,
        };
        let n = self.image.as_ref().map_or(raw.len(), |i| i.n_unet);
        self.model = set_params(self.model.clone(), &raw[..n]);
        self.params = raw;
        Ok(())
    }

    /// Shapes of every trained tensor: the U-Net's, then an image run's encoder's.
    fn all_shapes(&self) -> Vec<Vec<usize>> {
        let mut shapes = param_shapes(&self.model);
        if let Some(img) = &self.image {
            shapes.extend(img.shapes());
        }
        shapes
    }
}
