//! The two samplers draw from the same trained model: on the shipped maze policy, stochastic
//! DDPM over all 100 steps and deterministic DDIM move the agent the same way at the same speed;
//! the sampler is an inference setting that survives save and load and is left out of
//! `policy.json` when it is the default.

use ipso_policy::DiffusionPolicy;
use ipso_policy::schedule::Sampler;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn maze_policy() -> DiffusionPolicy {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/maze");
    DiffusionPolicy::load(std::path::Path::new(dir)).expect("the shipped maze policy loads")
}

/// Mean displacement over the executed steps of every sample, and the mean speed per step.
fn executed_motion(p: &DiffusionPolicy, seqs: &[f32]) -> ([f64; 2], f64) {
    let (h, a) = (p.horizon(), p.action_dim());
    let (from, to) = (
        p.meta.obs_steps - 1,
        p.meta.obs_steps - 1 + p.meta.action_steps,
    );
    let (mut sum, mut speed, mut n) = ([0.0f64; 2], 0.0f64, 0usize);
    for seq in seqs.chunks_exact(h * a) {
        for step in seq.chunks_exact(a).take(to).skip(from) {
            sum[0] += step[0] as f64;
            sum[1] += step[1] as f64;
            speed += (step[0] as f64).hypot(step[1] as f64);
            n += 1;
        }
    }
    let n = n as f64;
    ([sum[0] / n, sum[1] / n], speed / n)
}

#[test]
fn ddpm_and_ddim_draw_the_same_behaviour_from_one_model() {
    let ddim = maze_policy();
    assert_eq!(ddim.meta.schedule.sampler, Sampler::Ddim, "the default");
    let ddpm = ddim.clone().with_sampler(Sampler::Ddpm);
    // Agent in the top-left corridor of the large maze, goal at the far right.
    let obs = [1.0f32, 1.0, 7.0, 10.0, 1.0, 1.0, 7.0, 10.0];
    let draw = |p: &DiffusionPolicy, seed| {
        p.sample(&obs, 32, &mut ChaCha8Rng::seed_from_u64(seed))
            .unwrap()
    };
    let (a, b) = (draw(&ddim, 1), draw(&ddpm, 1));
    assert_eq!(draw(&ddpm, 1), b, "same seed, same DDPM draws");
    assert_ne!(a, b, "the samplers differ");
    let ((da, sa), (db, sb)) = (executed_motion(&ddim, &a), executed_motion(&ddpm, &b));
    let cos = (da[0] * db[0] + da[1] * db[1]) / (da[0].hypot(da[1]) * db[0].hypot(db[1]));
    println!("DDIM: mean step {da:?}, speed {sa:.3}; DDPM: mean step {db:?}, speed {sb:.3}");
    assert!(sa > 0.05, "the DDIM agent moves ({sa})");
    assert!(cos > 0.9, "same heading: cosine {cos}");
    assert!((sb / sa - 1.0).abs() < 0.3, "same speed: {sa} vs {sb}");
}

#[test]
fn the_sampler_is_saved_with_the_policy_and_the_default_is_not_written() {
    let dir = std::env::temp_dir().join(format!("ipso-sampler-{}", std::process::id()));
    let ddim = maze_policy();
    ddim.save(&dir.join("ddim")).unwrap();
    let text = std::fs::read_to_string(dir.join("ddim/policy.json")).unwrap();
    assert!(!text.contains("sampler"), "the default is left out");
    ddim.clone()
        .with_sampler(Sampler::Ddpm)
        .save(&dir.join("ddpm"))
        .unwrap();
    let text = std::fs::read_to_string(dir.join("ddpm/policy.json")).unwrap();
    assert!(text.contains("\"sampler\": \"ddpm\""), "{text}");
    let back = DiffusionPolicy::load(&dir.join("ddpm")).unwrap();
    assert_eq!(back.meta.schedule.sampler, Sampler::Ddpm);
    std::fs::remove_dir_all(&dir).ok();
}

/// Spread of the samples' mean executed step: the root mean square distance of each sample's
/// mean step from the mean over all samples.
fn spread(p: &DiffusionPolicy, seqs: &[f32]) -> f64 {
    let per = p.horizon() * p.action_dim();
    let means: Vec<[f64; 2]> = seqs
        .chunks_exact(per)
        .map(|s| executed_motion(p, s).0)
        .collect();
    let n = means.len() as f64;
    let c = [
        means.iter().map(|m| m[0]).sum::<f64>() / n,
        means.iter().map(|m| m[1]).sum::<f64>() / n,
    ];
    (means
        .iter()
        .map(|m| (m[0] - c[0]).powi(2) + (m[1] - c[1]).powi(2))
        .sum::<f64>()
        / n)
        .sqrt()
}

#[test]
fn a_lower_noise_scale_draws_closer_samples_and_is_saved_only_when_set() {
    let policy = maze_policy();
    assert_eq!(policy.meta.schedule.noise_scale, 1.0, "the default");
    for bad in [0.0f32, -1.0, f32::NAN, f32::INFINITY] {
        assert!(
            policy.clone().with_noise_scale(bad).is_err(),
            "noise scale {bad} accepted"
        );
    }
    // At a junction (cell (5, 5) of the large maze, goal far right) the draws differ.
    let obs = [5.0f32, 5.0, 7.0, 10.0, 5.0, 5.0, 7.0, 10.0];
    let draw = |p: &DiffusionPolicy| {
        p.sample(&obs, 64, &mut ChaCha8Rng::seed_from_u64(4))
            .unwrap()
    };
    let unit = policy.clone().with_noise_scale(1.0).unwrap();
    assert_eq!(
        draw(&unit),
        draw(&policy),
        "scale 1 is the policy's own sampling"
    );
    let cold = policy.clone().with_noise_scale(0.2).unwrap();
    let (s1, s02) = (spread(&policy, &draw(&policy)), spread(&cold, &draw(&cold)));
    println!("spread of the mean executed step: scale 1 {s1:.4}, scale 0.2 {s02:.4}");
    assert!(
        s1 > 0.0 && s02 < 0.7 * s1,
        "scale 0.2 spreads {s02}, scale 1 {s1}"
    );

    let dir = std::env::temp_dir().join(format!("ipso-noise-scale-{}", std::process::id()));
    policy.save(&dir.join("unit")).unwrap();
    let text = std::fs::read_to_string(dir.join("unit/policy.json")).unwrap();
    assert!(!text.contains("noise_scale"), "the default is left out");
    cold.save(&dir.join("cold")).unwrap();
    let back = DiffusionPolicy::load(&dir.join("cold")).unwrap();
    assert_eq!(back.meta.schedule.noise_scale, 0.2);
    assert_eq!(draw(&back), draw(&cold), "the scale survives save and load");
    std::fs::remove_dir_all(&dir).ok();
}
