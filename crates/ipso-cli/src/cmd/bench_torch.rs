//! The PyTorch side of `ipso bench policy`: runs `bench/torch_unet.py` for the same U-Net
//! config, batch sizes and thread count in a child process and reads back its JSON medians.
//!
//! Unless `OMP_WAIT_POLICY` is already set, the child runs with `OMP_WAIT_POLICY=PASSIVE`:
//! torch's default spinning OpenMP barriers collapse when the cores are shared with other work
//! (on this project's loaded 2-core machine, 10-60x slower forwards at B = 1).
//!
//! Failure to run the script (no Python, no torch, a crash) is reported as a message, never as
//! an error, so that the Rust numbers are still printed.

use ipso_policy::config::UnetConfig;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Environment variable naming the Python (with torch) used when `--torch-python` is absent.
pub const TORCH_PYTHON_ENV: &str = "IPSO_TORCH_PYTHON";

/// Medians measured by the PyTorch script for one config.
#[derive(Debug, Clone)]
pub struct TorchNumbers {
    /// Which module was timed (LeRobot's, or the script's own equivalent).
    pub module: String,
    /// torch version string.
    pub version: String,
    /// Threads torch ran with.
    pub threads: usize,
    /// Parameter count of the torch module.
    pub params: usize,
    /// (batch, forward ms) per batch size.
    pub forward: Vec<(usize, f64)>,
    /// (batch, training step ms): forward, MSE loss, backward, AdamW step.
    pub train: Option<(usize, f64)>,
}

impl TorchNumbers {
    /// Forward median for batch `b`, if measured.
    pub fn forward_ms(&self, b: usize) -> Option<f64> {
        self.forward.iter().find(|(x, _)| *x == b).map(|(_, t)| *t)
    }
}

/// The Python to use: the flag, else [`TORCH_PYTHON_ENV`], else none.
pub fn resolve_python(flag: Option<PathBuf>) -> Option<PathBuf> {
    flag.or_else(|| {
        std::env::var_os(TORCH_PYTHON_ENV)
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
    })
}

/// The last `n` lines of `text`.
fn tail(text: &str, n: usize) -> String {
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..].join("\n")
}

/// Run `script` with `python` for `cfg`; `Err` carries a human-readable reason (with the
/// script's stderr tail when it ran and failed).
pub fn run_torch(
    python: &Path,
    script: &Path,
    cfg: &UnetConfig,
    batches: &[usize],
    train_batch: usize,
    threads: usize,
) -> Result<TorchNumbers, String> {
    let unet = serde_json::to_string(cfg).map_err(|e| e.to_string())?;
    let list: Vec<String> = batches.iter().map(ToString::to_string).collect();
    let args = [
        "--unet".to_string(),
        unet,
        "--batches".to_string(),
        list.join(","),
        "--train-batch".to_string(),
        train_batch.to_string(),
        "--threads".to_string(),
        threads.to_string(),
    ];
    let text = run_script(python, script, &args)?;
    parse(&text)
}

/// Run `python script ARGS --out TMP` (with [`omp_wait_policy`]) and return what it wrote to
/// TMP; `Err` carries a human-readable reason, with the script's stderr tail when it failed.
pub fn run_script(python: &Path, script: &Path, args: &[String]) -> Result<String, String> {
    if !script.is_file() {
        return Err(format!("torch script {} not found", script.display()));
    }
    let stem = script
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("torch");
    let out = std::env::temp_dir().join(format!("ipso-{stem}-{}.json", std::process::id()));
    let mut cmd = Command::new(python);
    if std::env::var_os("OMP_WAIT_POLICY").is_none() {
        cmd.env("OMP_WAIT_POLICY", "PASSIVE");
    }
    let result = cmd
        .arg(script)
        .args(args)
        .arg("--out")
        .arg(&out)
        .output()
        .map_err(|e| format!("cannot run {}: {e}", python.display()))?;
    if !result.status.success() {
        let stderr = String::from_utf8_lossy(&result.stderr);
        return Err(format!(
            "{} {} failed ({}); stderr tail:\n{}",
            python.display(),
            script.display(),
            result.status,
            tail(&stderr, 12)
        ));
    }
    let text = std::fs::read_to_string(&out)
        .map_err(|e| format!("torch script wrote no {}: {e}", out.display()))?;
    let _ = std::fs::remove_file(&out);
    Ok(text)
}

/// The OpenMP wait policy the torch child runs with.
pub fn omp_wait_policy() -> String {
    std::env::var("OMP_WAIT_POLICY").unwrap_or_else(|_| "PASSIVE".into())
}

/// Parse the script's JSON report (see `bench/torch_unet.py`).
pub fn parse(text: &str) -> Result<TorchNumbers, String> {
    let v: Value = serde_json::from_str(text).map_err(|e| format!("torch JSON: {e}"))?;
    let rows = v["results"]
        .as_array()
        .ok_or("torch JSON: no `results` array")?;
    let mut n = TorchNumbers {
        module: String::new(),
        version: v["torch"].as_str().unwrap_or("?").to_string(),
        threads: v["threads"].as_u64().unwrap_or(0) as usize,
        params: 0,
        forward: Vec::new(),
        train: None,
    };
    for r in rows {
        let batch = r["batch"].as_u64().ok_or("torch JSON: row without batch")? as usize;
        n.module = r["module"].as_str().unwrap_or("?").to_string();
        n.params = r["params"].as_u64().unwrap_or(0) as usize;
        if let Some(ms) = r["forward_ms"].as_f64() {
            n.forward.push((batch, ms));
        }
        if let Some(ms) = r["train_step_ms"].as_f64() {
            n.train = Some((batch, ms));
        }
    }
    Ok(n)
}

/// Parse `bench/torch_encoder.py`'s JSON report: its forward medians (as [`parse`]) and the
/// largest |torch - ipso| feature difference it measured.
pub fn parse_encoder(text: &str) -> Result<(TorchNumbers, f64), String> {
    let n = parse(text)?;
    let v: Value = serde_json::from_str(text).map_err(|e| format!("torch JSON: {e}"))?;
    let diff = v["max_abs_feature_diff"]
        .as_f64()
        .ok_or("torch JSON: no `max_abs_feature_diff`")?;
    Ok((n, diff))
}

#[cfg(test)]
mod tests {
    use super::{parse, parse_encoder, tail};

    #[test]
    fn parses_the_encoder_script_report() {
        let text = r#"{"impl": "pytorch", "torch": "2.16.0", "threads": 2,
            "max_abs_feature_diff": 2.5e-6, "results": [
            {"module": "lerobot.DiffusionRgbEncoder", "params": 11170240, "batch": 1,
             "forward_ms": 9.5, "reps": 50},
            {"module": "lerobot.DiffusionRgbEncoder", "params": 11170240, "batch": 128,
             "forward_ms": 700.25, "reps": 3}]}"#;
        let (n, diff) = parse_encoder(text).expect("valid");
        assert_eq!(diff, 2.5e-6);
        assert_eq!(n.module, "lerobot.DiffusionRgbEncoder");
        assert_eq!(n.params, 11_170_240);
        assert_eq!(n.threads, 2);
        assert_eq!(n.forward_ms(1), Some(9.5));
        assert_eq!(n.forward_ms(128), Some(700.25));
        assert_eq!(n.forward_ms(64), None);
        assert_eq!(n.train, None);
        // A report without the feature difference (the U-Net script's) is refused.
        let unet = text.replace("\"max_abs_feature_diff\": 2.5e-6,", "");
        assert!(
            parse_encoder(&unet)
                .unwrap_err()
                .contains("max_abs_feature_diff")
        );
        assert!(parse_encoder("not json").is_err());
    }

    #[test]
    fn parses_the_script_report() {
        let text = r#"{"impl": "pytorch", "torch": "2.15.0", "threads": 2, "results": [
            {"config": "custom", "module": "m", "params": 4559554, "batch": 1,
             "forward_ms": 3.5, "reps": 9},
            {"config": "custom", "module": "m", "params": 4559554, "batch": 256,
             "train_step_ms": 260.0, "reps": 5}]}"#;
        let n = parse(text).expect("valid");
        assert_eq!(n.params, 4_559_554);
        assert_eq!(n.threads, 2);
        assert_eq!(n.forward_ms(1), Some(3.5));
        assert_eq!(n.forward_ms(2), None);
        assert_eq!(n.train, Some((256, 260.0)));
        assert!(parse("not json").is_err());
        assert!(parse("{}").is_err());
    }

    #[test]
    fn tail_keeps_last_lines() {
        assert_eq!(tail("a\nb\nc", 2), "b\nc");
        assert_eq!(tail("a", 5), "a");
    }
}
