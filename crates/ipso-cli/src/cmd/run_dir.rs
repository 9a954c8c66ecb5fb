//! What every evaluation's output directory shares: `methods.json` recording what made the
//! results (so a resumed run never mixes settings or policies), and the weight fingerprint.

use anyhow::{Context, Result, bail};
use std::path::Path;

/// FNV-1a hash of a file (a policy's or a model's weights), so results of a retrained model
/// are never mixed with older ones.
pub fn file_fingerprint(file: &Path) -> Result<String> {
    let bytes = std::fs::read(file).with_context(|| format!("cannot read {}", file.display()))?;
    let hash = bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    });
    Ok(format!("{hash:016x}"))
}

/// Record `identity` (method, seed, settings, fingerprints…) in `out/methods.json`; when the
/// directory already holds results made with another identity, refuse.
pub fn check_same_settings(out: &Path, identity: &serde_json::Value) -> Result<()> {
    let path = out.join("methods.json");
    if let Ok(text) = std::fs::read_to_string(&path) {
        let before: serde_json::Value = serde_json::from_str(&text)
            .with_context(|| format!("{} is not valid JSON", path.display()))?;
        if &before != identity {
            bail!(
                "{} holds results made with other settings ({}); use another --out or delete it",
                out.display(),
                path.display()
            );
        }
    }
    std::fs::write(&path, serde_json::to_string_pretty(identity)?)
        .with_context(|| format!("cannot write {}", path.display()))
}
