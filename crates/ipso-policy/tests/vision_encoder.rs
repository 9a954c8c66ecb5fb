//! The whole image encoder on a small configuration: its training gradients against burn
//! autodiff of the same network (and central differences on sampled entries), batch
//! consistency, crops, the condition layout, and bad inputs and tensors as clear errors.

use burn::tensor::activation::{relu, softmax};
use burn::tensor::module::{conv2d, max_pool2d};
use burn::tensor::ops::{ConvOptions, MaxPoolOptions};
use burn::tensor::{Device, Tensor, TensorData};
use ipso_policy::unet::NamedTensor;
use ipso_policy::vision::{
    CondLayout, CropAt, EncoderConfig, RgbEncoder, VisionError, centre_crop, random_crops,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// 44 x 44 frames, 40 x 40 crops: maps 20, 10, 10, 5, 3, 2 pixels wide.
fn small() -> EncoderConfig {
    EncoderConfig {
        channels: 3,
        image_h: 44,
        image_w: 44,
        crop_h: 40,
        crop_w: 40,
        widths: [16, 16, 32, 48],
        keypoints: 4,
    }
}

/// A random encoder whose norm affines are perturbed (γ ≠ 1, β ≠ 0).
fn encoder(cfg: &EncoderConfig, seed: u64) -> RgbEncoder {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let base = RgbEncoder::random(cfg, &mut rng).unwrap();
    let specs = cfg.param_specs();
    let values = base
        .values()
        .iter()
        .zip(&specs)
        .map(|(v, (name, shape))| {
            if shape.len() == 1 && name.starts_with("backbone") {
                v.iter()
                    .map(|x| x + rng.random_range(-0.3f32..0.3))
                    .collect()
            } else {
                v.clone()
            }
        })
        .collect();
    RgbEncoder::from_values(cfg, values).unwrap()
}

fn images(cfg: &EncoderConfig, n: usize, seed: u64) -> Vec<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n * cfg.channels * cfg.image_h * cfg.image_w)
        .map(|_| rng.random_range(-1.5f32..1.5))
        .collect()
}

fn shape(cfg: &EncoderConfig, n: usize) -> [usize; 4] {
    [n, cfg.channels, cfg.image_h, cfg.image_w]
}

/// The encoder in burn ops (NCHW) on the crops, each parameter a flat leaf in torch layout.
fn burn_features(cfg: &EncoderConfig, leaves: &[Tensor<1>], x: Tensor<4>) -> Tensor<2> {
    let specs = cfg.param_specs();
    let mut i = 0;
    let mut next = |shape: &[usize]| {
        assert_eq!(specs[i].1, shape, "{}", specs[i].0);
        i += 1;
        leaves[i - 1].clone()
    };
    let conv =
        |x: Tensor<4>, w: Tensor<1>, c: [usize; 4], b: Option<Tensor<1>>, s: usize, p: usize| {
            conv2d(
                x,
                w.reshape(c),
                b,
                ConvOptions::new([s, s], [p, p], [1, 1], 1),
            )
        };
    let gn = |x: Tensor<4>, g: Tensor<1>, b: Tensor<1>| {
        let [n, c, h, w] = x.dims();
        let xg = x.reshape([n, c / 16, 16 * h * w]);
        let xc = xg.clone() - xg.mean_dim(2);
        let var = (xc.clone() * xc.clone()).mean_dim(2);
        let xh = (xc / (var + 1e-5).sqrt()).reshape([n, c, h, w]);
        xh * g.reshape([1, c, 1, 1]) + b.reshape([1, c, 1, 1])
    };
    let w = cfg.widths;
    let c0 = [w[0], cfg.channels, 7, 7];
    let mut h = conv(x, next(&c0), c0, None, 2, 3);
    h = relu(gn(h, next(&[w[0]]), next(&[w[0]])));
    let pool = MaxPoolOptions {
        kernel_size: [3, 3],
        stride: [2, 2],
        padding: [(1, 1), (1, 1)],
        dilation: [1, 1],
        ceil_mode: false,
    };
    h = max_pool2d(h, pool);
    let mut c_in = w[0];
    for (s, &ws) in w.iter().enumerate() {
        for j in 0..2 {
            let (cin, st) = if j == 0 {
                (c_in, if s > 0 { 2 } else { 1 })
            } else {
                (ws, 1)
            };
            let c1 = [ws, cin, 3, 3];
            let mut y = conv(h.clone(), next(&c1), c1, None, st, 1);
            y = relu(gn(y, next(&[ws]), next(&[ws])));
            let c2 = [ws, ws, 3, 3];
            y = conv(y, next(&c2), c2, None, 1, 1);
            y = gn(y, next(&[ws]), next(&[ws]));
            let res = if j == 0 && (s > 0 || c_in != ws) {
                let cd = [ws, cin, 1, 1];
                let r = conv(h, next(&cd), cd, None, st, 0);
                gn(r, next(&[ws]), next(&[ws]))
            } else {
                h
            };
            h = relu(y + res);
        }
        c_in = ws;
    }
    let k = cfg.keypoints;
    let ck = [k, w[3], 1, 1];
    let kw = next(&ck);
    let logits = conv(h, kw, ck, Some(next(&[k])), 1, 0);
    let [n, _, fh, fw] = logits.dims();
    let p = softmax(logits.reshape([n, k, fh * fw]), 2);
    let f = cfg.feature_dim();
    let (ow, ob) = (next(&[f, f]), next(&[f]));
    let grid = ipso_policy::vision::ops::pos_grid(fh, fw);
    let device = p.device();
    let coord = |axis: usize| {
        let v: Vec<f32> = (0..fh * fw).map(|px| grid[2 * px + axis]).collect();
        Tensor::<3>::from_data(TensorData::new(v, [1, 1, fh * fw]), &device)
    };
    let ex = (p.clone() * coord(0)).sum_dim(2);
    let ey = (p * coord(1)).sum_dim(2);
    let kp = Tensor::cat(vec![ex, ey], 2).reshape([n, 2 * k]);
    relu(kp.matmul(ow.reshape([f, f]).transpose()) + ob.reshape([1, f]))
}

/// Crops as NCHW floats for burn.
fn cropped(cfg: &EncoderConfig, img: &[f32], crops: &[CropAt]) -> Vec<f32> {
    let (c, h, w) = (cfg.channels, cfg.image_h, cfg.image_w);
    let mut out = Vec::new();
    for (b, &(top, left)) in crops.iter().enumerate() {
        for ch in 0..c {
            for y in 0..cfg.crop_h {
                let o = ((b * c + ch) * h + top + y) * w + left;
                out.extend_from_slice(&img[o..o + cfg.crop_w]);
            }
        }
    }
    out
}

#[test]
fn gradients_match_burn_autodiff_and_central_differences() {
    let cfg = small();
    let enc = encoder(&cfg, 1);
    let n = 5;
    let img = images(&cfg, n, 2);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let crops = random_crops(&cfg, n, &mut rng);
    let f = cfg.feature_dim();
    let r: Vec<f32> = (0..n * f).map(|_| rng.random_range(-1.0f32..1.0)).collect();
    let (feat, tape) = enc.forward_train(&img, shape(&cfg, n), &crops).unwrap();
    assert_eq!(
        feat,
        enc.forward_crops(&img, shape(&cfg, n), &crops).unwrap()
    );
    assert!(
        feat.iter().filter(|&&v| v > 0.0).count() > n * f / 4,
        "features mostly alive"
    );
    let grads = enc.backward(&tape, &r).unwrap();

    let d = Device::flex().autodiff();
    let specs = cfg.param_specs();
    let leaves: Vec<Tensor<1>> = enc
        .values()
        .iter()
        .map(|v| Tensor::<1>::from_data(TensorData::new(v.clone(), [v.len()]), &d).require_grad())
        .collect();
    let x = Tensor::<4>::from_data(
        TensorData::new(cropped(&cfg, &img, &crops), [n, 3, cfg.crop_h, cfg.crop_w]),
        &d,
    );
    let out = burn_features(&cfg, &leaves, x);
    let bfeat: Vec<f32> = out.clone().into_data().try_to_vec().unwrap();
    let ferr = feat
        .iter()
        .zip(&bfeat)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f32::max);
    println!("features vs burn: max abs error {ferr:e}");
    assert!(ferr < 1e-4);
    let rt = Tensor::<2>::from_data(TensorData::new(r.clone(), [n, f]), &d);
    let bgrads = (out * rt).sum().backward();
    assert_eq!(grads.len(), specs.len() - 1, "every parameter, no pos_grid");
    let mut worst = 0.0f32;
    for ((g, leaf), (name, _)) in grads.iter().zip(&leaves).zip(&specs) {
        let want: Vec<f32> = leaf
            .grad(&bgrads)
            .unwrap()
            .into_data()
            .try_to_vec()
            .unwrap();
        let scale = want.iter().fold(1e-3f32, |m, v| m.max(v.abs()));
        let err = g
            .iter()
            .zip(&want)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f32::max)
            / scale;
        worst = worst.max(err);
        assert!(
            err < 1e-3,
            "{name}: relative error {err} vs burn (scale {scale})"
        );
    }
    println!(
        "all {} parameter gradients vs burn: max relative error {worst:e}",
        grads.len()
    );

    // Central differences of the f32 forward (step 3e-3) at each tensor's largest entry of
    // the gradient: f32 rounding and the ReLU / max-pool kinks the step crosses limit this to
    // a coarse check (10% of the tensor's gradient scale; the worst seen is about 5%); the
    // tight references are burn above and the f64 per-layer checks (`vision_gradients.rs`).
    let loss = |values: Vec<Vec<f32>>| -> f64 {
        let e = RgbEncoder::from_values(&cfg, values).unwrap();
        let y = e.forward_crops(&img, shape(&cfg, n), &crops).unwrap();
        y.iter()
            .zip(&r)
            .map(|(a, b)| (*a as f64) * (*b as f64))
            .sum()
    };
    let mut worst = 0.0f64;
    for (t, g) in grads.iter().enumerate() {
        let scale = g.iter().fold(0.0f32, |m, v| m.max(v.abs())) as f64;
        let i = (0..g.len()).fold(0, |b, i| if g[i].abs() > g[b].abs() { i } else { b });
        let h = 3e-3f32;
        let mut up = enc.values().to_vec();
        up[t][i] += h;
        let mut down = enc.values().to_vec();
        down[t][i] -= h;
        let fd = (loss(up) - loss(down)) / (2.0 * h as f64);
        let err = (fd - g[i] as f64).abs() / (0.1 * scale + 1e-3);
        worst = worst.max(err);
        assert!(err <= 1.0, "{} [{i}]: fd {fd} vs {}", specs[t].0, g[i]);
    }
    println!(
        "central differences at each tensor's largest gradient: max error / tolerance {worst:.3}"
    );
}

#[test]
fn batches_and_crops_are_consistent() {
    let cfg = small();
    let enc = encoder(&cfg, 4);
    let n = 7;
    let img = images(&cfg, n, 5);
    let all = enc.forward(&img, shape(&cfg, n)).unwrap();
    let per = cfg.channels * cfg.image_h * cfg.image_w;
    for b in 0..n {
        let one = enc
            .forward(&img[b * per..(b + 1) * per], shape(&cfg, 1))
            .unwrap();
        assert_eq!(&one[..], &all[b * 8..(b + 1) * 8], "frame {b}");
    }
    assert_eq!(centre_crop(&cfg), (2, 2));
    assert_eq!(centre_crop(&EncoderConfig::resnet18()), (6, 6));
    let c = vec![centre_crop(&cfg); n];
    assert_eq!(enc.forward_crops(&img, shape(&cfg, n), &c).unwrap(), all);
    let mut r1 = ChaCha8Rng::seed_from_u64(9);
    let mut r2 = ChaCha8Rng::seed_from_u64(9);
    let crops = random_crops(&cfg, 200, &mut r1);
    assert_eq!(crops, random_crops(&cfg, 200, &mut r2));
    assert!(crops.iter().all(|&(y, x)| y <= 4 && x <= 4));
    assert!(crops.contains(&(0, 0)) && crops.contains(&(4, 4)));
}

#[test]
fn condition_is_state_then_feature_per_step() {
    let layout = CondLayout {
        obs_steps: 2,
        state_dim: 2,
        feature_dim: 3,
    };
    let states = [1.0, 2.0, 3.0, 4.0];
    let feats = [10.0, 11.0, 12.0, 20.0, 21.0, 22.0];
    let cond = layout.compose(&states, &feats, 1).unwrap();
    assert_eq!(
        cond,
        vec![1.0, 2.0, 10.0, 11.0, 12.0, 3.0, 4.0, 20.0, 21.0, 22.0]
    );
    let (ds, df) = layout.split(&cond, 1).unwrap();
    assert_eq!((&ds[..], &df[..]), (&states[..], &feats[..]));
    assert!(layout.compose(&states, &feats[..5], 1).is_err());
}

#[test]
fn bad_images_and_tensors_are_clear_errors() {
    let cfg = small();
    let enc = encoder(&cfg, 6);
    let img = images(&cfg, 2, 7);
    // Wrong size or channel count: the error says what was given and what is expected.
    for bad in [
        [2, 3, 40, 44],
        [2, 1, 44, 44],
        [2, 4, 44, 44],
        [2, 3, 96, 96],
    ] {
        let e = enc.forward(&img, bad).err().unwrap();
        assert!(matches!(e, VisionError::Image { .. }), "{e}");
        assert!(e.to_string().contains("(N, 3, 44, 44)"), "{e}");
    }
    let e = enc.forward(&img[1..], shape(&cfg, 2)).err().unwrap();
    assert!(
        matches!(e, VisionError::Input { what: "images", .. }),
        "{e}"
    );
    let mut nan = img.clone();
    nan[100] = f32::NAN;
    let e = enc.forward(&nan, shape(&cfg, 2)).err().unwrap();
    assert!(
        matches!(e, VisionError::NonFinite { index: 100, .. }),
        "{e}"
    );
    let e = enc
        .forward_crops(&img, shape(&cfg, 2), &[(0, 0), (5, 0)])
        .err()
        .unwrap();
    assert!(matches!(e, VisionError::Input { what: "crops", .. }), "{e}");
    let e = enc
        .forward_crops(&img, shape(&cfg, 2), &[(0, 0)])
        .err()
        .unwrap();
    assert!(matches!(e, VisionError::Input { what: "crops", .. }), "{e}");
    let (_, tape) = enc
        .forward_train(&img, shape(&cfg, 2), &[(0, 0), (1, 1)])
        .unwrap();
    assert!(enc.backward(&tape, &[0.0; 3]).is_err());
    assert!(enc.forward(&[], [0, 3, 44, 44]).unwrap().is_empty());

    // Tensors: missing, misshapen, NaN, each named; a bad config is refused.
    let named = enc.named_tensors("diffusion.rgb_encoder.");
    type Shaped = (Vec<usize>, Vec<f32>);
    fn getter<'a>(
        named: &'a [NamedTensor],
        skip: &'a str,
        edit: impl Fn(&mut Shaped) + 'a,
    ) -> impl Fn(&str) -> Option<Shaped> + 'a {
        move |n: &str| {
            let t = named.iter().find(|t| t.name == n && n != skip)?;
            let mut v = (t.shape.clone(), t.data.clone());
            edit(&mut v);
            Some(v)
        }
    }
    let get = |skip: &'static str, edit: fn(&mut Shaped)| getter(&named, skip, edit);
    let p = "diffusion.rgb_encoder.";
    let e = RgbEncoder::from_tensors(&cfg, p, get("diffusion.rgb_encoder.out.bias", |_| ()))
        .err()
        .unwrap();
    assert!(
        e.to_string().contains("diffusion.rgb_encoder.out.bias"),
        "{e}"
    );
    let e = RgbEncoder::from_tensors(&cfg, p, get("", |v| v.0.reverse()))
        .err()
        .unwrap();
    assert!(matches!(e, VisionError::Shape { .. }), "{e}");
    let e = RgbEncoder::from_tensors(&cfg, p, get("", |v| v.1[0] = f32::INFINITY))
        .err()
        .unwrap();
    assert!(
        matches!(e, VisionError::BadValues { ref name, .. } if name == "diffusion.rgb_encoder.backbone.0.weight"),
        "{e}"
    );
    let mut bad = cfg.clone();
    bad.widths[1] = 24;
    assert!(matches!(
        RgbEncoder::from_tensors(&bad, p, |_| None),
        Err(VisionError::Config(_))
    ));
    bad = cfg.clone();
    bad.crop_h = 50;
    assert!(matches!(
        RgbEncoder::random(&bad, &mut ChaCha8Rng::seed_from_u64(0)),
        Err(VisionError::Config(_))
    ));
}
