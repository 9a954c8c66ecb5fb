#!/usr/bin/env python3
"""PyTorch baseline for the conditional U-Net1D of shared/spec/diffusion-policy.md.

Times the forward at several batch sizes and one AdamW training step, on the small
([64, 128, 256]) and large ([256, 512, 1024]) configs, with torch.set_num_threads(2), and prints
JSON (medians). Uses LeRobot's DiffusionConditionalUnet1d when `lerobot` imports, else the
equivalent module below (same structure, parameter names and count); `--check DIR` first loads
DIR/model.safetensors into the module and compares with DIR/unet_io.safetensors.

    python bench/torch_unet.py [--configs small,large] [--batches 1,64,256,1024]
        [--module auto|lerobot|ours] [--check crates/ipso-policy/tests/fixtures/lerobot_tiny]
        [--unet '{"action_dim": 2, "horizon": 16, ...}'] [--out F]

`--unet` takes the fields of ipso's `UnetConfig` as JSON (action_dim, horizon, cond_dim,
down_dims, kernel_size, n_groups, step_embed_dim) and times that one network instead of the
named configs (`ipso bench policy --torch-python` uses it).

LeRobot (pip `lerobot`) imports only with several of its dependencies installed (datasets,
accelerate, imageio, deepdiff, av, diffusers, einops, torchvision, draccus).
"""

import argparse
import json
import math
import statistics
import time

import torch
from torch import nn


class SinusoidalPosEmb(nn.Module):
    def __init__(self, dim):
        super().__init__()
        self.dim = dim

    def forward(self, t):
        half = self.dim // 2
        freq = torch.exp(torch.arange(half, device=t.device) * -(math.log(10000) / (half - 1)))
        arg = t[:, None] * freq[None, :]
        return torch.cat((arg.sin(), arg.cos()), dim=-1)


class Conv1dBlock(nn.Module):
    """Conv1d -> GroupNorm -> Mish, as `.block.{0,1,2}`."""

    def __init__(self, c_in, c_out, k, n_groups):
        super().__init__()
        self.block = nn.Sequential(
            nn.Conv1d(c_in, c_out, k, padding=k // 2), nn.GroupNorm(n_groups, c_out), nn.Mish()
        )

    def forward(self, x):
        return self.block(x)


class ResBlock(nn.Module):
    def __init__(self, c_in, c_out, cond_dim, k, n_groups):
        super().__init__()
        self.c_out = c_out
        self.conv1 = Conv1dBlock(c_in, c_out, k, n_groups)
        self.cond_encoder = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, 2 * c_out))
        self.conv2 = Conv1dBlock(c_out, c_out, k, n_groups)
        self.residual_conv = nn.Conv1d(c_in, c_out, 1) if c_in != c_out else nn.Identity()

    def forward(self, x, cond):
        h = self.conv1(x)
        e = self.cond_encoder(cond).unsqueeze(-1)
        h = e[:, : self.c_out] * h + e[:, self.c_out :]
        return self.conv2(h) + self.residual_conv(x)


class Unet1d(nn.Module):
    """Conditional U-Net1D with LeRobot's parameter names (`down_modules.i.j.conv1.block.0` ...)."""

    def __init__(self, action_dim, cond_dim, down_dims, k=5, n_groups=8, step_dim=128):
        super().__init__()
        self.diffusion_step_encoder = nn.Sequential(
            SinusoidalPosEmb(step_dim),
            nn.Linear(step_dim, 4 * step_dim),
            nn.Mish(),
            nn.Linear(4 * step_dim, step_dim),
        )
        fd = step_dim + cond_dim
        dims = [action_dim] + list(down_dims)
        pairs = list(zip(dims[:-1], dims[1:]))
        self.down_modules = nn.ModuleList()
        for i, (ci, co) in enumerate(pairs):
            last = i == len(pairs) - 1
            self.down_modules.append(nn.ModuleList([
                ResBlock(ci, co, fd, k, n_groups),
                ResBlock(co, co, fd, k, n_groups),
                nn.Conv1d(co, co, 3, 2, 1) if not last else nn.Identity(),
            ]))
        mid = dims[-1]
        self.mid_modules = nn.ModuleList([ResBlock(mid, mid, fd, k, n_groups) for _ in range(2)])
        self.up_modules = nn.ModuleList()
        for ci, co in reversed(pairs[1:]):
            self.up_modules.append(nn.ModuleList([
                ResBlock(2 * co, ci, fd, k, n_groups),
                ResBlock(ci, ci, fd, k, n_groups),
                nn.ConvTranspose1d(ci, ci, 4, 2, 1),
            ]))
        self.final_conv = nn.Sequential(
            Conv1dBlock(dims[1], dims[1], k, n_groups), nn.Conv1d(dims[1], action_dim, 1)
        )

    def forward(self, x, timestep, global_cond):
        x = x.transpose(1, 2)  # (B, T, A) -> (B, A, T)
        cond = torch.cat([self.diffusion_step_encoder(timestep), global_cond], dim=-1)
        skips = []
        for res1, res2, down in self.down_modules:
            x = res2(res1(x, cond), cond)
            skips.append(x)
            x = down(x)
        for m in self.mid_modules:
            x = m(x, cond)
        for res1, res2, up in self.up_modules:
            x = torch.cat((x, skips.pop()), dim=1)
            x = up(res2(res1(x, cond), cond))
        return self.final_conv(x).transpose(1, 2)


MODULE = "auto"


def make(action_dim, cond_dim, down_dims, k, n_groups, step_dim, horizon):
    """LeRobot's module when importable (and --module is not `ours`), else ours; returns
    (module, which)."""
    try:
        if MODULE == "ours":
            raise ImportError("--module ours")
        from lerobot.configs.types import FeatureType, PolicyFeature
        from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig
        from lerobot.policies.diffusion.modeling_diffusion import DiffusionConditionalUnet1d

        cfg = DiffusionConfig(
            horizon=horizon, down_dims=tuple(down_dims), kernel_size=k, n_groups=n_groups,
            diffusion_step_embed_dim=step_dim,
            input_features={"observation.state": PolicyFeature(FeatureType.STATE, (2,)),
                            "observation.environment_state": PolicyFeature(FeatureType.ENV, (18,))},
            output_features={"action": PolicyFeature(FeatureType.ACTION, (action_dim,))},
        )
        return DiffusionConditionalUnet1d(cfg, cond_dim), "lerobot.DiffusionConditionalUnet1d"
    except Exception:  # noqa: BLE001 - any import/config failure falls back to ours
        if MODULE == "lerobot":
            raise
        return Unet1d(action_dim, cond_dim, down_dims, k, n_groups, step_dim), "bench.Unet1d"


def check(directory):
    from safetensors.torch import load_file

    cfg = json.load(open(f"{directory}/config.json"))
    feats = cfg["input_features"]
    cond_dim = cfg["n_obs_steps"] * sum(f["shape"][0] for f in feats.values() if f["type"] != "VISUAL")
    net, which = make(cfg["output_features"]["action"]["shape"][0], cond_dim, cfg["down_dims"],
                      cfg["kernel_size"], cfg["n_groups"], cfg["diffusion_step_embed_dim"], cfg["horizon"])
    sd = {k.removeprefix("diffusion.unet."): v for k, v in load_file(f"{directory}/model.safetensors").items()
          if k.startswith("diffusion.unet.")}
    net.load_state_dict(sd, strict=True)
    io = load_file(f"{directory}/unet_io.safetensors")
    with torch.no_grad():
        out = net(io["sample"], io["timestep"], global_cond=io["global_cond"])
    return {"module": which, "max_abs_error": float((out - io["output"]).abs().max())}


def median_time(f, budget=1.5, lo=3, hi=50):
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
    ap.add_argument("--configs", default="small,large")
    ap.add_argument("--batches", default="1,64,256,1024")
    ap.add_argument("--train-batch", type=int, default=256)
    ap.add_argument("--seconds", type=float, default=1.5)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--check", default=None)
    ap.add_argument("--out", default=None)
    ap.add_argument("--module", choices=["auto", "lerobot", "ours"], default="auto")
    ap.add_argument("--unet", default=None, help="UnetConfig fields as JSON (one custom config)")
    a = ap.parse_args()
    global MODULE
    MODULE = a.module
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    report = {"impl": "pytorch", "torch": torch.__version__, "threads": torch.get_num_threads()}
    if a.check:
        report["check"] = check(a.check)
    named = {"small": [64, 128, 256], "large": [256, 512, 1024]}
    base = {"action_dim": 2, "horizon": 16, "cond_dim": 40, "kernel_size": 5, "n_groups": 8,
            "step_embed_dim": 128}
    if a.unet:
        configs = [("custom", {**base, **json.loads(a.unet)})]
    else:
        configs = [(n, {**base, "down_dims": named[n]}) for n in a.configs.split(",")]
    rows = []
    for name, u in configs:
        horizon, action_dim, cond_dim = u["horizon"], u["action_dim"], u["cond_dim"]
        net, which = make(action_dim, cond_dim, u["down_dims"], u["kernel_size"], u["n_groups"],
                          u["step_embed_dim"], horizon)
        params = sum(p.numel() for p in net.parameters())
        for b in [int(s) for s in a.batches.split(",")]:
            x = torch.randn(b, horizon, action_dim)
            t = torch.randint(0, 100, (b,))
            c = torch.randn(b, cond_dim)
            net.eval()
            with torch.inference_mode():
                fwd, reps = median_time(lambda: net(x, t, global_cond=c), a.seconds)
            rows.append({"config": name, "module": which, "params": params, "batch": b,
                         "forward_ms": round(fwd * 1e3, 4), "reps": reps})
            print(f"{name} B={b}: forward {fwd * 1e3:.3f} ms ({reps} reps)", flush=True)
        net.train()
        opt = torch.optim.AdamW(net.parameters(), lr=1e-4, betas=(0.95, 0.999), eps=1e-8, weight_decay=1e-6)
        b = a.train_batch
        x, t, c, noise = torch.randn(b, horizon, action_dim), torch.randint(0, 100, (b,)), torch.randn(b, cond_dim), torch.randn(b, horizon, action_dim)

        def step():
            opt.zero_grad(set_to_none=True)
            loss = torch.nn.functional.mse_loss(net(x, t, global_cond=c), noise)
            loss.backward()
            opt.step()

        tr, reps = median_time(step, a.seconds)
        rows.append({"config": name, "module": which, "params": params, "batch": b,
                     "train_step_ms": round(tr * 1e3, 4), "reps": reps})
        print(f"{name} train step B={b}: {tr * 1e3:.3f} ms ({reps} reps)", flush=True)
    report["results"] = rows
    text = json.dumps(report, indent=1)
    print(text)
    if a.out:
        open(a.out, "w").write(text + "\n")


if __name__ == "__main__":
    main()
