#!/usr/bin/env python3
"""PyTorch baseline for the image encoder of shared/spec/diffusion-policy.md: LeRobot's
`DiffusionRgbEncoder` (ResNet-18, GroupNorm, SpatialSoftmax, Linear + ReLU, centre crop in eval
mode) loaded with ipso's weights, timed on ipso's frames.

    python bench/torch_encoder.py --tensors FILE --encoder '{"channels": 3, ...}'
        [--batches 1,128] [--threads 2] [--seconds 1.5] [--out F]

FILE (safetensors, written by `ipso bench policy --encoder`) holds the encoder's tensors under
LeRobot's names relative to `diffusion.rgb_encoder.` (backbone.0.weight, ..., pool.pos_grid),
`images` (N, C, H, W), the normalised frames, and `features` (N, 2K), ipso's features of them.
`--encoder` takes the fields of ipso's `EncoderConfig` as JSON. The forward at each batch size
B <= N runs on the first B frames (median wall time); `max_abs_feature_diff` is the largest
|torch - ipso| over all N frames' features. Prints and writes JSON.

Needs `lerobot` (its diffusion policy module) with torch and torchvision; there is no fallback.
"""

import argparse
import json
import math
import statistics
import time

import torch


def build(enc):
    """LeRobot's DiffusionRgbEncoder for ipso's EncoderConfig `enc` (a dict)."""
    from lerobot.configs.types import FeatureType, PolicyFeature
    from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig
    from lerobot.policies.diffusion.modeling_diffusion import DiffusionRgbEncoder

    if list(enc["widths"]) != [64, 128, 256, 512]:
        raise SystemExit(f"stage widths {enc['widths']} are not resnet18's [64, 128, 256, 512]")
    shape = (enc["channels"], enc["image_h"], enc["image_w"])
    cfg = DiffusionConfig(
        vision_backbone="resnet18",
        pretrained_backbone_weights=None,
        use_group_norm=True,
        spatial_softmax_num_keypoints=enc["keypoints"],
        crop_shape=(enc["crop_h"], enc["crop_w"]),
        input_features={"observation.image": PolicyFeature(FeatureType.VISUAL, shape),
                        "observation.state": PolicyFeature(FeatureType.STATE, (2,))},
        output_features={"action": PolicyFeature(FeatureType.ACTION, (2,))},
    )
    return DiffusionRgbEncoder(cfg)


def median_time(f, budget, lo=3, hi=50):
    f()
    t = time.perf_counter()
    f()
    first = time.perf_counter() - t
    times = []
    for _ in range(max(lo, min(hi, math.ceil(budget / max(first, 1e-9))))):
        t = time.perf_counter()
        f()
        times.append(time.perf_counter() - t)
    return statistics.median(times), len(times)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--tensors", required=True)
    ap.add_argument("--encoder", required=True, help="EncoderConfig fields as JSON")
    ap.add_argument("--batches", default="1,128")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seconds", type=float, default=1.5)
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    from safetensors.torch import load_file

    tensors = load_file(a.tensors)
    images, ours = tensors.pop("images"), tensors.pop("features")
    net = build(json.loads(a.encoder))
    net.load_state_dict(tensors, strict=True)
    net.eval()
    module = "lerobot.DiffusionRgbEncoder"
    params = sum(p.numel() for p in net.parameters())
    with torch.inference_mode():
        diff = float((net(images) - ours).abs().max())
    print(f"max |torch - ipso| feature difference over {images.shape[0]} frames: {diff:.3e}",
          flush=True)
    rows = []
    for b in [int(s) for s in a.batches.split(",")]:
        if b > images.shape[0]:
            raise SystemExit(f"batch {b} is larger than the {images.shape[0]} frames given")
        x = images[:b].contiguous()
        with torch.inference_mode():
            fwd, reps = median_time(lambda: net(x), a.seconds)
        rows.append({"module": module, "params": params, "batch": b,
                     "forward_ms": round(fwd * 1e3, 4), "reps": reps})
        print(f"encoder B={b}: forward {fwd * 1e3:.3f} ms ({reps} reps)", flush=True)
    report = {"impl": "pytorch", "torch": torch.__version__, "threads": torch.get_num_threads(),
              "max_abs_feature_diff": diff, "results": rows}
    text = json.dumps(report, indent=1)
    print(text)
    if a.out:
        open(a.out, "w").write(text + "\n")


if __name__ == "__main__":
    main()
