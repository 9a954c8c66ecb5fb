//! A policy directory's weights on disk: one `model.safetensors`, or, past a size limit,
//! shards `model-0000k-of-0000n.safetensors` listed by `model.safetensors.index.json` (the
//! Hugging Face layout), so that no single file of a large policy exceeds what a repository
//! takes.

use crate::error::{PolicyError, Result, io_err};
use crate::tensors::{ShapedData, read_tensor_file, write_tensor_file};
use crate::unet::NamedTensor;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The single weights file.
pub const WEIGHTS_FILE: &str = "model.safetensors";
/// The index of sharded weights.
pub const INDEX_FILE: &str = "model.safetensors.index.json";
/// Largest shard written by [`write_weights`] by default (bytes of tensor data): 20 MB.
pub const SHARD_BYTES: usize = 20_000_000;

/// `model.safetensors.index.json`: which shard holds each tensor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShardIndex {
    /// Free-form metadata (`total_size`: bytes of tensor data).
    #[serde(default)]
    pub metadata: BTreeMap<String, serde_json::Value>,
    /// Tensor name → shard file name (in the same directory).
    pub weight_map: BTreeMap<String, String>,
}

impl ShardIndex {
    /// The shard files it lists, each once, in name order.
    pub fn shard_files(&self) -> Vec<String> {
        let mut files: Vec<String> = self.weight_map.values().cloned().collect();
        files.sort();
        files.dedup();
        files
    }
}

/// Read and parse a shard index file.
fn read_shard_index(path: &Path) -> Result<ShardIndex> {
    let text = std::fs::read_to_string(path).map_err(io_err(path))?;
    serde_json::from_str(&text).map_err(|e| PolicyError::Parse {
        path: path.to_path_buf(),
        msg: e.to_string(),
    })
}

/// Name of shard `k` (1-based) of `n`.
fn shard_name(k: usize, n: usize) -> String {
    format!("model-{k:05}-of-{n:05}.safetensors")
}

/// Write `tensors` into `dir`: one [`WEIGHTS_FILE`] when their data fit in `max_bytes`, else
/// consecutive shards of at most `max_bytes` each (a larger tensor gets a shard of its own)
/// and an [`INDEX_FILE`]. Weight files of the other layout left in `dir` are removed, so a
/// directory never holds both.
pub fn write_weights(dir: &Path, tensors: &[NamedTensor], max_bytes: usize) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    remove_weights(dir)?;
    let bytes = |t: &NamedTensor| t.data.len() * 4;
    let total: usize = tensors.iter().map(bytes).sum();
    if total <= max_bytes {
        return write_tensor_file(&dir.join(WEIGHTS_FILE), tensors, None);
    }
    let mut groups: Vec<Vec<NamedTensor>> = vec![Vec::new()];
    let mut size = 0;
    for t in tensors {
        let last = groups.last_mut().expect("one group");
        if !last.is_empty() && size + bytes(t) > max_bytes {
            groups.push(Vec::new());
            size = 0;
        }
        size += bytes(t);
        groups.last_mut().expect("one group").push(t.clone());
    }
    let n = groups.len();
    let mut index = ShardIndex {
        metadata: BTreeMap::from([("total_size".to_string(), total.into())]),
        weight_map: BTreeMap::new(),
    };
    for (k, group) in groups.iter().enumerate() {
        let name = shard_name(k + 1, n);
        write_tensor_file(&dir.join(&name), group, None)?;
        for t in group {
            index.weight_map.insert(t.name.clone(), name.clone());
        }
    }
    let path = dir.join(INDEX_FILE);
    let text = serde_json::to_string_pretty(&index).expect("index serialises");
    crate::error::write_file(&path, text)
}

/// Remove `dir`'s weight files of either layout (before writing new ones).
fn remove_weights(dir: &Path) -> Result<()> {
    let entries = std::fs::read_dir(dir).map_err(io_err(dir))?;
    for entry in entries {
        let path = entry.map_err(io_err(dir))?.path();
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        let shard = name.starts_with("model-") && name.ends_with(".safetensors");
        if shard || name == WEIGHTS_FILE || name == INDEX_FILE {
            std::fs::remove_file(&path).map_err(io_err(&path))?;
        }
    }
    Ok(())
}

/// `dir`'s shard index, or None when its weights are the one [`WEIGHTS_FILE`] (also when
/// neither file exists: reading it then names the missing file). The one place that decides
/// the layout; a shard name that leaves the directory is refused here.
fn shard_index(dir: &Path) -> Result<Option<ShardIndex>> {
    let index_path = dir.join(INDEX_FILE);
    if dir.join(WEIGHTS_FILE).exists() || !index_path.exists() {
        return Ok(None);
    }
    let index = read_shard_index(&index_path)?;
    for shard in index.weight_map.values() {
        if Path::new(shard).components().count() != 1 || shard.contains("..") {
            return Err(PolicyError::Safetensors {
                path: index_path,
                msg: format!("shard `{shard}` is not a file name in {dir:?}"),
            });
        }
    }
    Ok(Some(index))
}

/// The files that hold `dir`'s weights, in a fixed order: [`WEIGHTS_FILE`], or the
/// [`INDEX_FILE`] and then its shards in name order (what a fingerprint of the weights reads).
pub fn weight_files(dir: &Path) -> Result<Vec<PathBuf>> {
    Ok(match shard_index(dir)? {
        None => vec![dir.join(WEIGHTS_FILE)],
        Some(index) => std::iter::once(dir.join(INDEX_FILE))
            .chain(index.shard_files().iter().map(|s| dir.join(s)))
            .collect(),
    })
}

/// Read `dir`'s weights: [`WEIGHTS_FILE`] if present, else the shards its [`INDEX_FILE`]
/// lists. Refused with the file named: a missing or unreadable shard, a shard name that
/// leaves the directory, a tensor the index places in a shard that lacks it, or one found in
/// two shards.
pub fn read_weights(dir: &Path) -> Result<BTreeMap<String, ShapedData>> {
    let Some(index) = shard_index(dir)? else {
        return read_tensor_file(&dir.join(WEIGHTS_FILE));
    };
    let bad = |msg: String| PolicyError::Safetensors {
        path: dir.join(INDEX_FILE),
        msg,
    };
    let mut out = BTreeMap::new();
    for shard in &index.shard_files() {
        for (name, tensor) in read_tensor_file(&dir.join(shard))? {
            if out.insert(name.clone(), tensor).is_some() {
                return Err(bad(format!("tensor `{name}` is in more than one shard")));
            }
        }
    }
    for (name, shard) in &index.weight_map {
        if !out.contains_key(name) {
            return Err(bad(format!(
                "tensor `{name}` is listed in `{shard}` but missing there"
            )));
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tensor(name: &str, n: usize, v: f32) -> NamedTensor {
        NamedTensor {
            name: name.to_string(),
            shape: vec![n],
            data: vec![v; n],
        }
    }

    fn tmp(tag: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("ipso-weights-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn weights_past_the_limit_are_sharded_and_read_back_whole() {
        let dir = tmp("shard");
        // 40 + 40 + 80 + 24 bytes with a 100-byte limit: [a, b] [c] [d] — c would overflow
        // the first shard, and d the second.
        let ts = [
            tensor("a", 10, 1.0),
            tensor("b", 10, 2.0),
            tensor("c", 20, 3.0),
            tensor("d", 6, 4.0),
        ];
        write_weights(&dir, &ts, 100).unwrap();
        assert!(!dir.join(WEIGHTS_FILE).exists());
        let text = std::fs::read_to_string(dir.join(INDEX_FILE)).unwrap();
        let index: ShardIndex = serde_json::from_str(&text).unwrap();
        assert_eq!(index.weight_map["a"], "model-00001-of-00003.safetensors");
        assert_eq!(index.weight_map["b"], "model-00001-of-00003.safetensors");
        assert_eq!(index.weight_map["c"], "model-00002-of-00003.safetensors");
        assert_eq!(index.weight_map["d"], "model-00003-of-00003.safetensors");
        assert_eq!(index.metadata["total_size"], 184);
        let back = read_weights(&dir).unwrap();
        assert_eq!(back.len(), 4);
        for t in &ts {
            assert_eq!(back[&t.name], (t.shape.clone(), t.data.clone()));
        }
        // Rewritten under the limit, the directory holds one file and no stale shard.
        write_weights(&dir, &ts[..2], 100).unwrap();
        assert!(dir.join(WEIGHTS_FILE).exists());
        assert!(!dir.join(INDEX_FILE).exists());
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
        assert_eq!(read_weights(&dir).unwrap().len(), 2);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_broken_shard_index_is_refused_with_the_reason() {
        let dir = tmp("broken");
        let ts = [tensor("a", 10, 1.0), tensor("b", 10, 2.0)];
        write_weights(&dir, &ts, 40).unwrap();
        let index_path = dir.join(INDEX_FILE);
        let text = std::fs::read_to_string(&index_path).unwrap();
        let mut index: ShardIndex = serde_json::from_str(&text).unwrap();
        let write = |i: &ShardIndex| {
            std::fs::write(&index_path, serde_json::to_string(i).unwrap()).unwrap()
        };

        // A tensor listed in a shard that lacks it.
        index
            .weight_map
            .insert("ghost".into(), "model-00001-of-00002.safetensors".into());
        write(&index);
        let e = read_weights(&dir).unwrap_err().to_string();
        assert!(e.contains("`ghost`") && e.contains("missing"), "{e}");

        // A tensor found in two shards (shard 2 overwritten by a copy of shard 1).
        index.weight_map.remove("ghost");
        write(&index);
        let (s1, s2) = (
            dir.join("model-00001-of-00002.safetensors"),
            dir.join("model-00002-of-00002.safetensors"),
        );
        let kept = std::fs::read(&s2).unwrap();
        std::fs::copy(&s1, &s2).unwrap();
        let e = read_weights(&dir).unwrap_err().to_string();
        assert!(
            e.contains("`a`") && e.contains("more than one shard"),
            "{e}"
        );
        std::fs::write(&s2, kept).unwrap();
        assert_eq!(read_weights(&dir).unwrap().len(), 2);

        // A shard name leaving the directory.
        index
            .weight_map
            .insert("a".into(), "../x.safetensors".into());
        write(&index);
        let e = read_weights(&dir).unwrap_err().to_string();
        assert!(e.contains("not a file name"), "{e}");

        // A missing shard names its path.
        index
            .weight_map
            .insert("a".into(), "model-00001-of-00002.safetensors".into());
        write(&index);
        std::fs::remove_file(dir.join("model-00002-of-00002.safetensors")).unwrap();
        let e = read_weights(&dir).unwrap_err().to_string();
        assert!(e.contains("model-00002-of-00002"), "{e}");

        // An index that does not parse.
        std::fs::write(&index_path, "{").unwrap();
        let e = read_weights(&dir).unwrap_err().to_string();
        assert!(e.contains(INDEX_FILE), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
