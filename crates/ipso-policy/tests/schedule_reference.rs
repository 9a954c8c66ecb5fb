//! DDPM and DDIM against the diffusers reference vectors in `fixtures/ddpm_reference.json`.

mod common;

use common::max_err;

use ipso_policy::schedule::{NoiseSchedule, ScheduleConfig};
use serde_json::Value;

fn reference() -> Value {
    let p = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/ddpm_reference.json"
    );
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

fn floats(v: &Value) -> Vec<f32> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap() as f32)
        .collect()
}

const TOL: f32 = 1e-6;

#[test]
fn betas_and_alphas_cumprod_match() {
    let r = reference();
    let s = NoiseSchedule::new(ScheduleConfig::default()).unwrap();
    let betas: Vec<f32> = s.betas.iter().map(|&b| b as f32).collect();
    let ac: Vec<f32> = s.alphas_cumprod.iter().map(|&a| a as f32).collect();
    assert!(max_err(&betas, &floats(&r["betas"])) <= TOL);
    assert!(max_err(&ac, &floats(&r["alphas_cumprod"])) <= TOL);
    assert!((s.betas[0] - 0.00063128).abs() < 1e-8);
    assert!((s.alphas_cumprod[99] - 2.43e-7).abs() < 1e-9);
    assert!((s.betas[99] - 0.999).abs() < 1e-7);
}

#[test]
fn ddim_timesteps_match() {
    let r = reference();
    let s = NoiseSchedule::new(ScheduleConfig::default()).unwrap();
    let want: Vec<usize> = r["ddim_timesteps_10"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap() as usize)
        .collect();
    assert_eq!(s.ddim_timesteps(10), want);
}

#[test]
fn ddpm_x0_estimates_and_variances_match() {
    let r = reference();
    let s = NoiseSchedule::new(ScheduleConfig::default()).unwrap();
    let x = floats(&r["sample"]);
    let e = floats(&r["model_output"]);
    let zeros = vec![0.0; x.len()];
    for step in r["ddpm_steps"].as_array().unwrap() {
        let t = step["t"].as_u64().unwrap() as usize;
        let (_, x0) = s.ddpm_step(&x, &e, t, &zeros);
        assert!(
            max_err(&x0, &floats(&step["pred_original_sample"])) <= TOL,
            "t={t}"
        );
        let var = step["variance"].as_f64().unwrap();
        assert!((s.ddpm_variance(t) - var).abs() <= 1e-6, "t={t}");
    }
}

#[test]
fn ddim_steps_match() {
    let r = reference();
    let s = NoiseSchedule::new(ScheduleConfig::default()).unwrap();
    let x = floats(&r["sample"]);
    let e = floats(&r["model_output"]);
    let ts = s.ddim_timesteps(10);
    for (i, step) in r["ddim_steps"].as_array().unwrap().iter().enumerate() {
        let t = step["t"].as_u64().unwrap() as usize;
        assert_eq!(t, ts[i]);
        let (prev, x0) = s.ddim_step(&x, &e, t, ts.get(i + 1).copied());
        let ep = max_err(&prev, &floats(&step["prev_sample"]));
        assert!(ep <= TOL, "t={t}: {ep}");
        assert!(
            max_err(&x0, &floats(&step["pred_original_sample"])) <= TOL,
            "t={t}"
        );
    }
}

#[test]
fn add_noise_matches() {
    let r = reference();
    let s = NoiseSchedule::new(ScheduleConfig::default()).unwrap();
    let a = &r["add_noise"];
    let t = a["t"].as_u64().unwrap() as usize;
    let x = floats(&r["sample"]);
    let got = s.add_noise(&x, &floats(&a["noise"]), &[t]);
    assert!(max_err(&got, &floats(&a["noisy"])) <= TOL);
}

#[test]
fn noise_level_maps_to_discrete_step() {
    let s = NoiseSchedule::new(ScheduleConfig::default()).unwrap();
    assert_eq!(s.step_for_level(0.01), 0);
    assert_eq!(s.step_for_level(0.05), 4);
    assert_eq!(s.step_for_level(1.0), 99);
    assert!((s.alphas_cumprod[0] - 0.99937).abs() < 1e-5);
}
