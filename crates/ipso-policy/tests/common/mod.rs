//! What the policy crate's tests share.
#![allow(dead_code)]

/// The largest absolute difference of two equal-length slices.
pub fn max_err(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

/// A random image policy (nothing trained): agent (x, y) + one `encoder`-sized frame per step,
/// 2 steps, horizon 16 with 8 executed, a narrow U-Net, weights drawn from `seed`.
pub fn random_image_policy(
    encoder: ipso_policy::vision::EncoderConfig,
    seed: u64,
) -> ipso_policy::DiffusionPolicy {
    use ipso_policy::config::UnetConfig;
    use ipso_policy::image::ImageObs;
    use ipso_policy::policy::PolicyMeta;
    use ipso_policy::unet::{ConditionalUnet1d, reset_parameters};
    use ipso_policy::vision::{ImageNorm, RgbEncoder};
    use rand::SeedableRng;

    let (obs_steps, state) = (2, 2);
    let unet = UnetConfig {
        action_dim: 2,
        horizon: 16,
        cond_dim: obs_steps * (state + encoder.feature_dim()),
        down_dims: vec![16, 32],
        kernel_size: 5,
        n_groups: 8,
        step_embed_dim: 16,
    };
    let norm = |lo: f32, hi: f32| ipso_data::normalizer::MinMaxNormalizer {
        min: vec![lo; 2],
        max: vec![hi; 2],
    };
    let meta = PolicyMeta {
        unet: unet.clone(),
        schedule: ipso_policy::schedule::ScheduleConfig {
            ddim_steps: 4,
            ..Default::default()
        },
        obs_dim: state,
        obs_steps,
        action_steps: 8,
        obs_normalizer: norm(10.0, 500.0),
        obs_features: Default::default(),
        action_normalizer: norm(0.0, 512.0),
        train_step: 0,
        provenance: serde_json::json!({}),
    };
    let device = burn::tensor::Device::flex();
    let net = reset_parameters(ConditionalUnet1d::new(&unet, &device), seed);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let enc = RgbEncoder::random(&encoder, &mut rng).unwrap();
    let image = ImageObs {
        encoder,
        norm: ImageNorm {
            mean: vec![0.5, 0.45, 0.4],
            std: vec![0.25, 0.3, 0.2],
        },
    };
    ipso_policy::DiffusionPolicy::new_image(meta, net, image, enc, device).unwrap()
}
