//! `ipso import lerobot` / `ipso export lerobot` through the binary: a LeRobot 0.4.4 fixture
//! imports and exports again, and bad layouts and arguments exit non-zero with a clear message.

use ipso_policy::tensors::read_tensor_file;
use std::path::PathBuf;

mod common;

use common::scratch;

/// Run `ipso ARGS`: exit code, stdout, stderr.
fn ipso(args: &[&str]) -> (i32, String, String) {
    common::ipso_in(None, args)
}

fn fixture() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../ipso-policy/tests/fixtures/lerobot_processor_tiny")
}

fn s(p: &std::path::Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn import_then_export_through_the_binary() {
    let dir = scratch("ok");
    let native = dir.join("native");
    let (code, out, err) = ipso(&[
        "import",
        "lerobot",
        "--from",
        s(&fixture()),
        "--out",
        s(&native),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("processor files (LeRobot 0.4)"), "{out}");
    assert!(native.join("policy.json").is_file());
    let back = dir.join("lerobot");
    let io = back.join("io.safetensors");
    let (code, out, err) = ipso(&[
        "export",
        "lerobot",
        "--policy",
        s(&native),
        "--out",
        s(&back),
        "--io",
        s(&io),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains("observation.state (2) + observation.environment_state (18)"),
        "{out}"
    );
    for f in [
        "config.json",
        "model.safetensors",
        "policy_preprocessor.json",
        "policy_preprocessor_step_3_normalizer_processor.safetensors",
        "policy_postprocessor.json",
        "policy_postprocessor_step_0_unnormalizer_processor.safetensors",
        "io.safetensors",
    ] {
        assert!(back.join(f).is_file(), "{f}");
    }
    let read = |d: &std::path::Path| read_tensor_file(&d.join("model.safetensors")).unwrap();
    assert_eq!(read(&back), read(&fixture()));
}

#[test]
fn bad_layouts_and_arguments_exit_non_zero() {
    let dir = scratch("bad");
    let (code, _, err) = ipso(&[
        "import",
        "lerobot",
        "--from",
        "/nonexistent/lerobot",
        "--out",
        s(&dir.join("x")),
    ]);
    assert_eq!(code, 1);
    assert!(
        err.contains("cannot import the LeRobot policy") && err.contains("config.json"),
        "{err}"
    );

    let broken = dir.join("nopre");
    std::fs::create_dir_all(&broken).unwrap();
    for e in std::fs::read_dir(fixture()).unwrap() {
        let p = e.unwrap().path();
        std::fs::copy(&p, broken.join(p.file_name().unwrap())).unwrap();
    }
    std::fs::remove_file(broken.join("policy_preprocessor.json")).unwrap();
    let (code, _, err) = ipso(&[
        "import",
        "lerobot",
        "--from",
        s(&broken),
        "--out",
        s(&dir.join("y")),
    ]);
    assert_eq!(code, 1);
    assert!(err.contains("missing processor file"), "{err}");

    let (code, _, err) = ipso(&[
        "import",
        "lerobot",
        "--from",
        s(&broken),
        "--out",
        s(&broken),
    ]);
    assert_eq!(code, 1);
    assert!(err.contains("would be overwritten"), "{err}");

    let (code, _, err) = ipso(&[
        "export",
        "lerobot",
        "--policy",
        "/nonexistent/policy",
        "--out",
        s(&dir.join("z")),
    ]);
    assert_eq!(code, 1);
    assert!(err.contains("cannot load the policy"), "{err}");

    let maze = concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/maze");
    let (code, _, err) = ipso(&[
        "export",
        "lerobot",
        "--policy",
        maze,
        "--out",
        s(&dir.join("m")),
    ]);
    assert_eq!(code, 1);
    assert!(err.contains("cannot export"), "{err}");
    let (code, _, err) = ipso(&[
        "export",
        "lerobot",
        "--policy",
        maze,
        "--out",
        s(&dir.join("m")),
        "--state-dim",
        "0",
    ]);
    assert_eq!(code, 2, "{err}");
}
