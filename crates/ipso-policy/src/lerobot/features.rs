//! LeRobot's feature vocabulary — feature names, types (`STATE`, `ENV`, `VISUAL`, `ACTION`) and
//! normalisation modes — and where each input feature sits in the condition, in LeRobot's
//! order and in ipso's.
//!
//! LeRobot builds one condition step as [state, image features, environment state]; ipso's
//! observation step is [environment state, state] (PushT keypoints: the 18 block keypoint
//! values, then the agent's 2). The two orders differ only by a permutation of the U-Net's
//! condition columns, which import and export apply to the FiLM weights (exact: Mish and the
//! concatenation act element-wise).

use crate::error::{PolicyError, Result};
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::path::Path;

/// LeRobot's name of the agent's own state.
pub const STATE_KEY: &str = "observation.state";
/// LeRobot's name of the environment state (PushT: the block keypoints).
pub const ENV_KEY: &str = "observation.environment_state";
/// LeRobot's name of a single camera image (the image policy's frame).
pub const IMAGE_KEY: &str = "observation.image";
/// LeRobot's name of the action.
pub const ACTION_KEY: &str = "action";

/// A LeRobot feature type.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum FeatureType {
    /// The agent's state.
    State,
    /// The environment state.
    Env,
    /// Camera images.
    Visual,
    /// Actions.
    Action,
}

impl FeatureType {
    /// Every type a diffusion policy uses.
    pub const ALL: [FeatureType; 4] = [Self::Visual, Self::State, Self::Env, Self::Action];

    /// LeRobot's spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::State => "STATE",
            Self::Env => "ENV",
            Self::Visual => "VISUAL",
            Self::Action => "ACTION",
        }
    }

    /// Parse LeRobot's spelling.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.as_str() == s)
    }
}

/// A LeRobot normalisation mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NormMode {
    /// 2 (x − min) / (max − min) − 1.
    MinMax,
    /// (x − mean) / std.
    MeanStd,
    /// Min-max with the 1st and 99th percentiles.
    Quantiles,
    /// Min-max with the 10th and 90th percentiles.
    Quantile10,
    /// Left as it is (LeRobot's mode for a type the mapping does not name).
    Identity,
}

impl NormMode {
    const ALL: [NormMode; 5] = [
        Self::MinMax,
        Self::MeanStd,
        Self::Quantiles,
        Self::Quantile10,
        Self::Identity,
    ];

    /// LeRobot's spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::MinMax => "MIN_MAX",
            Self::MeanStd => "MEAN_STD",
            Self::Quantiles => "QUANTILES",
            Self::Quantile10 => "QUANTILE10",
            Self::Identity => "IDENTITY",
        }
    }

    /// Parse LeRobot's spelling.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.as_str() == s)
    }
}

/// Which mode normalises each feature type (`normalization_mapping` / `norm_map`).
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct NormMap(pub BTreeMap<FeatureType, NormMode>);

impl NormMap {
    /// What ipso's export writes: min-max for every non-visual type, ENV included (ipso
    /// normalises the whole observation; LeRobot would leave an unnamed ENV as it is), and
    /// LeRobot's default MEAN_STD for images.
    pub fn ipso_export() -> Self {
        Self(BTreeMap::from([
            (FeatureType::Visual, NormMode::MeanStd),
            (FeatureType::State, NormMode::MinMax),
            (FeatureType::Env, NormMode::MinMax),
            (FeatureType::Action, NormMode::MinMax),
        ]))
    }

    /// The mode of a type: IDENTITY when the mapping does not name it, as in LeRobot.
    pub fn mode(&self, t: FeatureType) -> NormMode {
        self.0.get(&t).copied().unwrap_or(NormMode::Identity)
    }

    /// Parse a JSON object `{"STATE": "MIN_MAX", …}`.
    pub fn from_json(v: &Value, what: &str, path: &Path) -> Result<Self> {
        let obj = v
            .as_object()
            .ok_or_else(|| parse_err(path, format!("{what} must be an object")))?;
        let mut out = BTreeMap::new();
        for (k, m) in obj {
            let t = FeatureType::parse(k)
                .ok_or_else(|| parse_err(path, format!("{what}: unknown feature type `{k}`")))?;
            let mode = m.as_str().and_then(NormMode::parse).ok_or_else(|| {
                parse_err(
                    path,
                    format!("{what}: unknown normalisation mode {m} for {k}"),
                )
            })?;
            out.insert(t, mode);
        }
        Ok(Self(out))
    }

    /// As JSON, in LeRobot's order (VISUAL, STATE, ENV, ACTION).
    pub fn to_json(&self) -> Value {
        let mut m = serde_json::Map::new();
        for t in FeatureType::ALL {
            if let Some(mode) = self.0.get(&t) {
                m.insert(t.as_str().into(), json!(mode.as_str()));
            }
        }
        Value::Object(m)
    }
}

/// One feature: its LeRobot name, type and shape.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Feature {
    /// LeRobot name (`observation.state`, …).
    pub name: String,
    /// Its type.
    pub kind: FeatureType,
    /// Its shape (a vector feature: one entry).
    pub shape: Vec<usize>,
}

impl Feature {
    /// A vector feature of `width` values.
    pub fn vector(name: &str, kind: FeatureType, width: usize) -> Self {
        Self {
            name: name.to_string(),
            kind,
            shape: vec![width],
        }
    }

    /// Number of values.
    pub fn width(&self) -> usize {
        self.shape.iter().product()
    }
}

/// Parse a JSON feature dictionary (`input_features`, a processor's `features`).
pub fn features_from_json(v: &Value, what: &str, path: &Path) -> Result<Vec<Feature>> {
    let obj = v
        .as_object()
        .ok_or_else(|| parse_err(path, format!("{what} must be an object")))?;
    let mut out = Vec::new();
    for (name, f) in obj {
        let kind = f.get("type").and_then(Value::as_str).ok_or_else(|| {
            parse_err(
                path,
                format!("{what}: feature `{name}` has no string `type`"),
            )
        })?;
        let kind = FeatureType::parse(kind).ok_or_else(|| {
            parse_err(
                path,
                format!(
                    "{what}: feature `{name}` has unknown type `{kind}` (a diffusion policy uses STATE, ENV, VISUAL and ACTION)"
                ),
            )
        })?;
        let shape = f
            .get("shape")
            .and_then(Value::as_array)
            .and_then(|s| s.iter().map(Value::as_u64).collect::<Option<Vec<_>>>())
            .ok_or_else(|| {
                parse_err(
                    path,
                    format!("{what}: feature `{name}` needs a `shape` of non-negative integers"),
                )
            })?;
        out.push(Feature {
            name: name.clone(),
            kind,
            shape: shape.into_iter().map(|d| d as usize).collect(),
        });
    }
    Ok(out)
}

/// A feature dictionary as JSON.
pub fn features_to_json(features: &[Feature]) -> Value {
    let mut m = serde_json::Map::new();
    for f in features {
        m.insert(
            f.name.clone(),
            json!({"type": f.kind.as_str(), "shape": f.shape}),
        );
    }
    Value::Object(m)
}

/// The vector parts of one observation step: ipso holds [env, state], LeRobot's condition
/// [state, env] (an image part sits between them in LeRobot's condition; ipso's image policy
/// has no env).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ObsLayout {
    /// Width of `observation.state`.
    pub state: usize,
    /// Width of `observation.environment_state` (0: none).
    pub env: usize,
}

impl ObsLayout {
    /// Values per step.
    pub fn width(&self) -> usize {
        self.state + self.env
    }

    /// The ipso index of each LeRobot index within one step.
    pub fn lerobot_to_ipso(&self) -> Vec<usize> {
        let state = (0..self.state).map(|j| self.env + j);
        state.chain(0..self.env).collect()
    }

    /// The LeRobot index of each ipso index within one step.
    pub fn ipso_to_lerobot(&self) -> Vec<usize> {
        let env = (0..self.env).map(|j| self.state + j);
        env.chain(0..self.state).collect()
    }

    /// The input features LeRobot's config lists for this layout.
    pub fn features(&self) -> Vec<Feature> {
        let mut f = vec![Feature::vector(STATE_KEY, FeatureType::State, self.state)];
        if self.env > 0 {
            f.push(Feature::vector(ENV_KEY, FeatureType::Env, self.env));
        }
        f
    }
}

/// Reorder the global-condition columns of a FiLM weight (`…cond_encoder.1.weight`, torch
/// layout (out, step_embed + steps · step_width)): column `j` of each step moves to `map[j]`.
/// Any other tensor is left alone.
pub fn permute_condition(
    name: &str,
    shape: &[usize],
    data: &mut [f32],
    step_embed: usize,
    steps: usize,
    map: &[usize],
) -> Result<()> {
    if !name.ends_with("cond_encoder.1.weight") {
        return Ok(());
    }
    let width = map.len();
    let cols = step_embed + steps * width;
    if shape.len() != 2 || shape[1] != cols || data.len() != shape[0] * cols {
        return Err(PolicyError::ShapeMismatch {
            name: name.to_string(),
            expected: vec![shape.first().copied().unwrap_or(0), cols],
            found: shape.to_vec(),
        });
    }
    let old = data.to_vec();
    for (row_new, row_old) in data.chunks_exact_mut(cols).zip(old.chunks_exact(cols)) {
        for t in 0..steps {
            let base = step_embed + t * width;
            for (j, &to) in map.iter().enumerate() {
                row_new[base + to] = row_old[base + j];
            }
        }
    }
    Ok(())
}

/// A layout error naming its file.
pub(crate) fn parse_err(path: &Path, msg: String) -> PolicyError {
    PolicyError::Parse {
        path: path.to_path_buf(),
        msg,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_two_orders_are_inverse_permutations() {
        let l = ObsLayout { state: 2, env: 3 };
        let (a, b) = (l.lerobot_to_ipso(), l.ipso_to_lerobot());
        assert_eq!(a, vec![3, 4, 0, 1, 2]);
        for (j, &i) in a.iter().enumerate() {
            assert_eq!(b[i], j);
        }
        // One FiLM row: 1 embedding column, 2 steps of [s0 s1 e0 e1 e2] → [e0 e1 e2 s0 s1].
        let mut w: Vec<f32> = (0..11).map(|v| v as f32).collect();
        let shape = [1, 11];
        permute_condition("x.cond_encoder.1.weight", &shape, &mut w, 1, 2, &a).unwrap();
        assert_eq!(w, [0., 3., 4., 5., 1., 2., 8., 9., 10., 6., 7.]);
        permute_condition("x.cond_encoder.1.weight", &shape, &mut w, 1, 2, &b).unwrap();
        assert_eq!(w, (0..11).map(|v| v as f32).collect::<Vec<_>>());
    }
}
