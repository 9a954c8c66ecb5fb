#!/usr/bin/env python3
"""PyTorch counterpart of `ipso bench ipso`: the same IPSO replans on the same recorded planning
states, with the same settings, timed by phase.

    python bench/torch_ipso.py --task maze|pusht --policy DIR --states FILE --settings JSON
        --repeats R --threads T [--dynamics DIR] [--limit N] --out OUT.json
        [--module auto|lerobot|ours] [--check-io FILE] [--check-only]

`ipso bench ipso --torch-python PY` runs it with exactly the first line's arguments
(crates/ipso-cli/src/cmd/bench_ipso_torch.rs), with OMP_WAIT_POLICY=PASSIVE unless set, and
reads back `planned_call`, `phases` and `policy_call` from --out. `--settings` is the Rust
`MethodSettings` as JSON (margin, swept_agent, ipso {threshold, w_align, w_env, w_margin,
alignment, cem, proposals, speeds, noise_rounds, noise_std, policy_samples, extensions}); the
extensions are ignored (the reference method: none on). Run it by hand from the repository root,
e.g.

    OMP_WAIT_POLICY=PASSIVE /work/venv-lerobot/bin/python bench/torch_ipso.py --task maze \
        --policy models/maze --states bench/states/maze.json --settings '{}' --repeats 1 \
        --threads 2 --limit 4 --out /tmp/torch_ipso.json

(`{}`: the task's defaults, as `MethodSettings::maze()` / `::pusht()` give them).
`--check-io FILE` also compares this script's DDIM draws with ipso's own, from the round-trip
file `ipso export lerobot --policy DIR --out D --io FILE` writes (observation histories, a start
noise and ipso's executed actions from it; PushT only: the maze policy's Fourier features do not
export); `--check-only` stops after the checks.

The U-Net is LeRobot's `DiffusionConditionalUnet1d` when `lerobot` imports (else the module of
the same parameter names in bench/torch_unet.py), loaded from DIR/model.safetensors
(`diffusion.unet.*`, strict: every tensor of the file must be consumed and every parameter
filled, or the script fails).

One call (per state: one untimed warm-up, then R timed; each repeat also a timed policy call,
the same state with no obstacle), as crates/ipso-steer/src/ipso/{mod,plan}.rs do it:
  policy draws   `policy_samples` DDIM draws (the schedule's `ddim_steps`, clipped x0, eta 0)
                 at batch = policy_samples: normalised history -> condition (min-max, then the
                 Fourier features of `obs_features`), noise, the U-Net per step, unnormalise.
  check          G of the first draw from index obs_steps - 1 on (its rollout counts under
                 dynamics, the rest under g); Σ violations <= threshold ends the call.
  plan           `proposals` radial proposals (maze: constant displacements, PushT: targets
                 marching from the agent; `noise_rounds` of noise + 3-tap smoothing) + the
                 draws, normalised and scored in one batch; the best `elites` fit CEM's first
                 Gaussian and join its first population; `iterations` populations of
                 `population`, each scored once: w_align C_pi + w_env G + w_margin margin
                 (+ w_goal x goal distance, 0 in the reference). C_pi = ||tau - x0_hat(tau +
                 sigma eps, k)|| with k = step_for_level(noise_level), `draws` batched U-Net
                 forwards over the whole population per score (common noise when asked).
  maze G         rollout: the clamped integrator s' = s + clip(a, max_step 0.2) over the
                 batch; G: per predicted step, the segment prev -> p against every obstacle
                 cell square (Liang-Barsky, as ObstacleSet::first_contact with radius 0);
                 margin: Σ relu(margin - sdf) with the exact signed distance (outside: to the
                 nearest obstacle square; inside: minus the distance to the nearest free
                 square, searched among the free cells within one cell of the obstacles'
                 bounding box, which is where the Rust ring search ends).
  PushT G        rollout: the keypoint MLP of --dynamics (agent_relative or absolute inputs,
                 SiLU, standardised in and out), one batched forward per predicted step, the
                 9 keypoints snapped to the least-squares rigid T (project_rigid) and the agent
                 replaced by the PD law (exact_agent) as the config asks; G: per predicted step
                 the T fitted to the keypoints (2-D Procrustes) and, per obstacle disc, the
                 agent disc's clearance (at the point, or along the step with swept_agent) and
                 the T's exact signed distance (the disc centre in the block frame against the
                 crossbar and stem boxes), the margin term, and the goal keypoint distance of
                 the last step, as PushTObstacleCost computes them.
Phases are wall times (time.perf_counter) summed over a call: policy_draws, alignment (C_pi),
dynamics (rollouts), g (environment cost less its rollouts), rest (the call less all of those:
proposals, CEM sampling / sorting / refitting, normalising, copies). Everything runs under
torch.inference_mode(); U-Net and MLP in float32, rollouts, G and CEM's Gaussian in float64
(as the Rust code keeps them).

Deviations from the Rust computation (none changes the amount or kind of work of a replan):
the random numbers come from torch's generator (seeded per call like the Rust bench, but other
numbers), so draws, plans and which calls plan differ (`calls_that_did_not_plan` counts the
timed obstacle calls whose first draw was already clear); G and the margins are computed
vectorised over the population (per step and obstacle: the same tests) instead of in per
sequence loops; the Rust MLP splits its batch into 128-row chunks over rayon, torch does one
matmul per layer; sums may round differently.
"""

import argparse
import json
import math
import os
import statistics
import sys
import time

import numpy as np
import torch

HERE = os.path.dirname(os.path.abspath(__file__))
PREFIX = "diffusion.unet."


# --------------------------------------------------------------------------------------------
# Timing
# --------------------------------------------------------------------------------------------

class Clock:
    """Wall time per phase of one call (env_cost includes dynamics, as in phases.rs)."""

    def __init__(self):
        self.policy_draws = 0.0
        self.alignment = 0.0
        self.dynamics = 0.0
        self.env_cost = 0.0


def f32(x):
    return float(np.float32(x))


# --------------------------------------------------------------------------------------------
# Policy: U-Net, schedule, normalisers, observation features
# --------------------------------------------------------------------------------------------

class MinMax:
    """MinMaxNormalizer of crates/ipso-data: x * s + o per dimension, f32."""

    def __init__(self, d):
        lo = np.asarray(d["min"], dtype=np.float32)
        hi = np.asarray(d["max"], dtype=np.float32)
        rng = hi - lo
        s = np.where(rng < np.float32(1e-6), np.float32(1.0), np.float32(2.0) / (rng + np.float32(1e-8)))
        o = np.where(rng < np.float32(1e-6), np.float32(-0.5) * (hi + lo), -lo * s - np.float32(1.0))
        self.s = torch.from_numpy(s.astype(np.float32))
        self.o = torch.from_numpy(o.astype(np.float32))

    def normalize(self, x):
        return x * self.s + self.o

    def unnormalize(self, x):
        return (x - self.o) / self.s


def make_unet(u, obs_dim, obs_steps, which):
    """LeRobot's module (unless `which` is 'ours'), else bench/torch_unet.py's; (module, name)."""
    errors = []
    if which in ("auto", "lerobot"):
        try:
            from lerobot.configs.types import FeatureType, PolicyFeature
            from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig
            from lerobot.policies.diffusion.modeling_diffusion import DiffusionConditionalUnet1d

            state = 2 if obs_dim > 2 else obs_dim
            feats = {"observation.state": PolicyFeature(FeatureType.STATE, (state,))}
            feats["observation.environment_state"] = PolicyFeature(FeatureType.ENV, (max(obs_dim - state, 1),))
            cfg = DiffusionConfig(
                n_obs_steps=obs_steps, horizon=u["horizon"], down_dims=tuple(u["down_dims"]),
                kernel_size=u["kernel_size"], n_groups=u["n_groups"],
                diffusion_step_embed_dim=u["step_embed_dim"], input_features=feats,
                output_features={"action": PolicyFeature(FeatureType.ACTION, (u["action_dim"],))},
            )
            return DiffusionConditionalUnet1d(cfg, u["cond_dim"]), "lerobot"
        except Exception as e:  # noqa: BLE001 - any import/config failure falls back to ours
            if which == "lerobot":
                raise
            errors.append(f"{type(e).__name__}: {e}")
    sys.path.insert(0, HERE)
    from torch_unet import Unet1d

    net = Unet1d(u["action_dim"], u["cond_dim"], u["down_dims"], u["kernel_size"], u["n_groups"],
                 u["step_embed_dim"])
    if errors:
        print(f"LeRobot's U-Net unavailable ({errors[0]}); using bench/torch_unet.py", file=sys.stderr)
    return net, "ours"


def load_unet_weights(net, path):
    """Load `diffusion.unet.*` strictly; every tensor of the file must be used."""
    from safetensors.torch import load_file

    raw = load_file(path)
    other = [k for k in raw if not k.startswith(PREFIX)]
    if other:
        raise SystemExit(f"{path}: tensors outside {PREFIX}*: {other[:5]}")
    sd = {k[len(PREFIX):]: v for k, v in raw.items()}
    res = net.load_state_dict(sd, strict=True)
    own = net.state_dict()
    assert not res.missing_keys and not res.unexpected_keys, res
    assert len(own) == len(sd), (len(own), len(sd))
    for k, v in sd.items():
        assert own[k].shape == v.shape, (k, own[k].shape, v.shape)
    return {"tensors": len(sd), "parameters": int(sum(v.numel() for v in sd.values()))}


class Policy:
    def __init__(self, directory, which):
        meta = json.load(open(os.path.join(directory, "policy.json")))
        self.meta = meta
        u = meta["unet"]
        self.H, self.A, self.cond_dim = u["horizon"], u["action_dim"], u["cond_dim"]
        self.obs_dim, self.To = meta["obs_dim"], meta["obs_steps"]
        self.action_steps = meta["action_steps"]
        self.octaves = (meta.get("obs_features") or {}).get("fourier_octaves", 0)
        width = self.obs_dim * (1 + 2 * self.octaves)
        assert self.To * width == self.cond_dim, "obs_steps x feature width != cond_dim"
        self.obs_norm = MinMax(meta["obs_normalizer"])
        self.act_norm = MinMax(meta["action_normalizer"])
        self.net, self.module = make_unet(u, self.obs_dim, self.To, which)
        self.weights = load_unet_weights(self.net, os.path.join(directory, "model.safetensors"))
        self.net.eval()
        self.sched = Schedule(meta["schedule"])

    def condition(self, obs):
        """Raw history (To * obs_dim,) -> condition row (1, cond_dim), as normalize_obs."""
        x = torch.as_tensor(obs, dtype=torch.float32).view(self.To, self.obs_dim)
        x = self.obs_norm.normalize(x)
        if self.octaves:
            parts = [x]
            for k in range(self.octaves):
                f = f32(math.pi * (1 << k))
                parts.append(torch.sin(f * x))
                parts.append(torch.cos(f * x))
            x = torch.cat(parts, dim=1)
        return x.reshape(1, self.cond_dim)

    def eps(self, x, t, cond):
        """ε_θ for a batch sharing one timestep and one condition row."""
        b = x.shape[0]
        return self.net(x, torch.full((b,), float(t), dtype=torch.float32), cond.expand(b, -1))

    def sample_normalized(self, cond, n, gen, noise=None):
        s = self.sched
        x = torch.randn(n, self.H, self.A, generator=gen) if noise is None else noise.clone()
        if s.noise_scale != 1.0:
            x = x * s.noise_scale
        if s.sampler == "ddpm":
            for t in reversed(range(s.T)):
                e = self.eps(x, t, cond)
                z = torch.randn(x.shape, generator=gen) if t > 0 else None
                x = s.ddpm_step(x, e, t, z)
            return x
        ts = s.ddim_timesteps()
        for i, t in enumerate(ts):
            e = self.eps(x, t, cond)
            x = s.ddim_step(x, e, t, ts[i + 1] if i + 1 < len(ts) else None)
        return x

    def sample(self, obs, n, gen):
        """n raw draws (n, H, A) for one raw history (the policy's `sample`)."""
        return self.act_norm.unnormalize(self.sample_normalized(self.condition(obs), n, gen))


class Schedule:
    """squaredcos_cap_v2 with the Rust rounding (β and ᾱ kept as f32)."""

    def __init__(self, cfg):
        self.T = cfg["num_train_steps"]
        self.clip = cfg.get("clip_sample", True)
        self.clip_range = cfg.get("clip_range", 1.0)
        self.ddim_steps = cfg["ddim_steps"]
        self.sampler = cfg.get("sampler", "ddim")
        self.noise_scale = cfg.get("noise_scale", 1.0)

        def abar(t):
            return math.cos((t + 0.008) / 1.008 * math.pi / 2) ** 2

        betas = [np.float32(min(1.0 - abar((i + 1) / self.T) / abar(i / self.T), 0.999)) for i in range(self.T)]
        acc, ac = 1.0, []
        for b in betas:
            acc *= float(np.float32(1.0) - b)
            acc = float(np.float32(acc))
            ac.append(np.float32(acc))
        self.ac = ac

    def step_for_level(self, level):
        k = int(round(level * self.T)) - 1
        return min(max(k, 0), self.T - 1)

    def ddim_timesteps(self):
        ratio = self.T // max(self.ddim_steps, 1)
        return [i * ratio for i in reversed(range(max(self.ddim_steps, 1)))]

    def coeffs(self, t):
        a = self.ac[t]
        return float(np.sqrt(a)), float(np.sqrt(np.float32(1.0) - a))

    def x0(self, x, e, t):
        sa, sb = self.coeffs(t)
        return (x - sb * e) / sa

    def ddim_step(self, x, e, t, prev):
        x0 = self.x0(x, e, t)
        if self.clip:
            x0 = x0.clamp(-self.clip_range, self.clip_range)
        ap = self.ac[prev] if prev is not None else np.float32(1.0)
        return float(np.sqrt(ap)) * x0 + float(np.sqrt(np.float32(1.0) - ap)) * e

    def ddpm_step(self, x, e, t, z):
        a = self.ac[t]
        ap = self.ac[t - 1] if t > 0 else np.float32(1.0)
        alpha = a / ap
        beta = np.float32(1.0) - alpha
        x0 = self.x0(x, e, t)
        if self.clip:
            x0 = x0.clamp(-self.clip_range, self.clip_range)
        c0 = float(np.sqrt(ap) * beta / (np.float32(1.0) - a))
        ct = float(np.sqrt(alpha) * (np.float32(1.0) - ap) / (np.float32(1.0) - a))
        out = c0 * x0 + ct * x
        if t > 0:
            var = max(float((np.float32(1.0) - ap) / (np.float32(1.0) - a) * beta), 1e-20)
            out = out + math.sqrt(var) * z
        return out


# --------------------------------------------------------------------------------------------
# Radial proposals (crates/ipso-steer/src/maze.rs, cost.rs)
# --------------------------------------------------------------------------------------------

def radial_proposals(m, horizon, speeds, rounds, noise, gen):
    """(m, H, 2) raw displacements, float64."""
    offset = float(torch.rand((), generator=gen, dtype=torch.float64)) * 2 * math.pi
    i = torch.arange(m, dtype=torch.float64)
    angle = offset + 2 * math.pi * i / m
    v = torch.tensor([speeds[j % len(speeds)] for j in range(m)], dtype=torch.float64)
    step = torch.stack([v * torch.sin(angle), v * torch.cos(angle)], dim=1)  # (m, 2)
    seq = step[:, None, :].expand(m, horizon, 2).clone()
    for _ in range(rounds):
        seq = seq + noise * torch.randn(seq.shape, generator=gen, dtype=torch.float64)
        lo = torch.cat([seq[:, :1], seq[:, :-1]], dim=1)
        hi = torch.cat([seq[:, 1:], seq[:, -1:]], dim=1)
        seq = (lo + seq + hi) / 3.0
    return seq


def radial_targets(agent, m, horizon, speeds, rounds, noise, start, gen):
    """PushT: targets marching from the agent from step `start` on, (m, H, 2) float64."""
    d = radial_proposals(m, horizon, speeds, rounds, noise, gen)
    d[:, :start] = 0.0
    a = torch.as_tensor(agent, dtype=torch.float64).expand(m, 1, 2)
    return torch.cumsum(torch.cat([a, d], dim=1), dim=1)[:, 1:]


# --------------------------------------------------------------------------------------------
# Maze: dynamics and G (crates/ipso-dynamics/src/maze.rs, crates/ipso-steer/src/maze.rs)
# --------------------------------------------------------------------------------------------

def point_box_distance(p, lo, hi):
    """p (..., 1, 2), boxes (C, 2) -> (..., C)."""
    d = torch.maximum(torch.clamp(lo - p, min=0.0), p - hi)
    return torch.hypot(d[..., 0], d[..., 1])


class MazeCost:
    def __init__(self, cells, margin, max_step=0.2, agent_radius=0.0):
        assert agent_radius == 0.0, "the maze agent is a point"
        self.max_step, self.margin = max_step, margin
        cells = sorted({(int(r), int(c)) for r, c in cells})
        self.n = len(cells)
        if self.n:
            cen = torch.tensor(cells, dtype=torch.float64)
            self.lo, self.hi = cen - 0.5, cen + 0.5
            rs = [r for r, _ in cells]
            cs = [c for _, c in cells]
            blocked = set(cells)
            free = [(r, c) for r in range(min(rs) - 1, max(rs) + 2) for c in range(min(cs) - 1, max(cs) + 2)
                    if (r, c) not in blocked]
            fc = torch.tensor(free, dtype=torch.float64)
            self.flo, self.fhi = fc - 0.5, fc + 0.5

    def rollout(self, pos, tail):
        a = torch.where(torch.isfinite(tail).all(-1, keepdim=True), tail, torch.zeros_like(tail))
        n = torch.hypot(a[..., 0], a[..., 1])
        scale = torch.where(n > self.max_step, self.max_step / n, torch.ones_like(n))
        d = a * scale[..., None]
        start = torch.as_tensor(pos[:2], dtype=torch.float64).expand(d.shape[0], 1, 2)
        return torch.cumsum(torch.cat([start, d], dim=1), dim=1)  # (N, h + 1, 2), row 0 = pos

    def evaluate(self, clock, plan_state, raw, start):
        """(violations, margin, goal) of raw displacement sequences (N, H, 2)."""
        tail = raw[:, start:].double()
        t = time.perf_counter()
        path = self.rollout(plan_state, tail)
        clock.dynamics += time.perf_counter() - t
        N = raw.shape[0]
        zero = torch.zeros(N, dtype=torch.float64)
        if self.n == 0:
            return zero, zero, zero
        a = path[:, :-1, None, :]  # (N, h, 1, 2)
        b = path[:, 1:, None, :]
        d = b - a
        lo, hi = self.lo, self.hi
        safe = torch.where(d == 0, torch.ones_like(d), d)
        ta, tb = (lo - a) / safe, (hi - a) / safe
        inside = (a >= lo) & (a <= hi)
        tmin = torch.where(d == 0, torch.where(inside, -math.inf, math.inf), torch.minimum(ta, tb))
        tmax = torch.where(d == 0, torch.where(inside, math.inf, -math.inf), torch.maximum(ta, tb))
        t0 = torch.clamp(tmin.amax(-1), min=0.0)
        t1 = torch.clamp(tmax.amin(-1), max=1.0)
        hit = (t0 <= t1).any(-1)  # (N, h)
        p = path[:, 1:, None, :]
        out = point_box_distance(p, lo, hi).amin(-1)
        inn = point_box_distance(p, self.flo, self.fhi).amin(-1)
        sdf = torch.where(out > 0, out, -inn)
        margin = torch.clamp(self.margin - sdf, min=0.0).sum(-1)
        return hit.sum(-1).double(), margin, zero


# --------------------------------------------------------------------------------------------
# PushT: learned keypoint dynamics and G (crates/ipso-dynamics/src/pusht, ipso-steer/src/pusht)
# --------------------------------------------------------------------------------------------

LOCAL_KP = torch.tensor([
    [9.269787, 90.040974], [-60.983472, -1.186730], [60.912756, -1.393364],
    [-0.270503, 25.543625], [-14.064928, 122.815854], [39.002739, 32.857404],
    [-39.966414, 32.729655], [-16.824344, 62.863179], [23.541461, -1.700288],
], dtype=torch.float64)
KC = LOCAL_KP.mean(0)
LOCAL_C = LOCAL_KP - KC
# The T's boxes in the body frame: (lo, hi) of the crossbar and the stem.
T_LO = torch.tensor([[-60.0, 0.0], [-15.0, 30.0]], dtype=torch.float64)
T_HI = torch.tensor([[60.0, 30.0], [15.0, 120.0]], dtype=torch.float64)


def fit_pose(kp):
    """Least-squares rigid T of keypoints (..., 9, 2): (cos, sin, x, y) each (...)."""
    wc = kp.mean(-2)
    w = kp - wc[..., None, :]
    dot = (LOCAL_C[:, 0] * w[..., 0] + LOCAL_C[:, 1] * w[..., 1]).sum(-1)
    cross = (LOCAL_C[:, 0] * w[..., 1] - LOCAL_C[:, 1] * w[..., 0]).sum(-1)
    ang = torch.atan2(cross, dot)
    c, s = torch.cos(ang), torch.sin(ang)
    x = wc[..., 0] - (c * KC[0] - s * KC[1])
    y = wc[..., 1] - (s * KC[0] + c * KC[1])
    return c, s, x, y


def world_kp(c, s, x, y):
    """(..., 9, 2) keypoints of poses."""
    c, s, x, y = (v[..., None] for v in (c, s, x, y))
    return torch.stack([c * LOCAL_KP[:, 0] - s * LOCAL_KP[:, 1] + x,
                        s * LOCAL_KP[:, 0] + c * LOCAL_KP[:, 1] + y], dim=-1)


def pd_matrix(k_p=100.0, k_v=20.0, dt=0.01, substeps=10):
    def run(p, v, a):
        for _ in range(substeps):
            v += (k_p * (a - p) + k_v * (0.0 - v)) * dt
            p += v * dt
        return p, v

    cols = [run(1.0, 0.0, 0.0), run(0.0, 1.0, 0.0), run(0.0, 0.0, 1.0)]
    return [[cols[0][0], cols[1][0], cols[2][0]], [cols[0][1], cols[1][1], cols[2][1]]]


class KeypointDynamics:
    def __init__(self, directory):
        from safetensors.torch import load_file

        self.cfg = json.load(open(os.path.join(directory, "config.json")))
        self.kind = self.cfg["features"]
        if self.kind not in ("agent_relative", "absolute"):
            raise SystemExit(f"{directory}: features {self.kind!r} not supported here")
        norm = json.load(open(os.path.join(directory, "normalizer.json")))
        f = lambda v: torch.tensor(v, dtype=torch.float32)  # noqa: E731
        self.in_mean, self.in_std = f(norm["input"]["mean"]), f(norm["input"]["std"])
        self.out_mean, self.out_std = f(norm["output"]["mean"]), f(norm["output"]["std"])
        st = load_file(os.path.join(directory, "model.safetensors"))
        sizes = self.cfg["sizes"]
        layers = len(sizes) - 1
        assert len(st) == 2 * layers, "dynamics tensors"
        self.w = [st[f"layer{i}.weight"].float() for i in range(layers)]
        self.b = [st[f"layer{i}.bias"].float() for i in range(layers)]
        for i in range(layers):
            assert tuple(self.w[i].shape) == (sizes[i], sizes[i + 1])
        self.rigid = self.cfg.get("project_rigid", False)
        self.exact_agent = self.cfg.get("exact_agent", False)
        self.law = pd_matrix()

    def mlp(self, x):
        h = x
        for i, (w, b) in enumerate(zip(self.w, self.b)):
            h = torch.addmm(b, h, w)
            if i + 1 < len(self.w):
                h = torch.nn.functional.silu(h)
        return h

    def step(self, prev, cur, a):
        """Next observations (N, 20) f64 from prev, cur (N, 20) f64 and actions (N, 2) f64."""
        ag = cur[:, 18:20]
        if self.kind == "agent_relative":
            kp = (cur[:, :18].view(-1, 9, 2) - ag[:, None, :]).reshape(-1, 18)
            x = torch.cat([kp, cur - prev, a - ag, ag], dim=1)
        else:
            x = torch.cat([prev, cur, a], dim=1)
        x = (x.float() - self.in_mean) / self.in_std
        d = (self.mlp(x) * self.out_std + self.out_mean).double()
        nxt = cur + d
        if self.rigid:
            kp = world_kp(*fit_pose(nxt[:, :18].reshape(-1, 9, 2))).reshape(-1, 18)
            nxt = torch.cat([kp, nxt[:, 18:]], dim=1)
        return nxt

    def predict(self, state, tail):
        """(N, h, 20) predicted observations for target sequences tail (N, h, 2) f64."""
        N, h = tail.shape[0], tail.shape[1]
        st = torch.as_tensor(state, dtype=torch.float64)
        prev = st[:20].expand(N, 20)
        cur = st[20:40].expand(N, 20)
        pos = st[38:40].expand(N, 2).clone()
        vel = st[40:42].expand(N, 2).clone()
        m = self.law
        out = []
        for k in range(h):
            a = tail[:, k]
            nxt = self.step(prev, cur, a)
            if self.exact_agent:
                pos, vel = (m[0][0] * pos + m[0][1] * vel + m[0][2] * a,
                            m[1][0] * pos + m[1][1] * vel + m[1][2] * a)
                nxt = torch.cat([nxt[:, :18], pos], dim=1)
            out.append(nxt)
            prev, cur = cur, nxt
        return torch.stack(out, dim=1)


class PushTCost:
    def __init__(self, model, obstacles, margin, swept, agent_radius=15.0):
        self.model, self.margin, self.swept, self.r_agent = model, margin, swept, agent_radius
        self.n = len(obstacles)
        self.cen = torch.tensor([o["center"] for o in obstacles], dtype=torch.float64).view(-1, 2)
        self.rad = torch.tensor([o["radius"] for o in obstacles], dtype=torch.float64)
        g = torch.tensor([math.cos(math.pi / 4)], dtype=torch.float64), torch.tensor([math.sin(math.pi / 4)], dtype=torch.float64)
        self.goal = world_kp(g[0], g[1], torch.tensor([256.0], dtype=torch.float64),
                             torch.tensor([256.0], dtype=torch.float64))[0]  # (9, 2)

    def evaluate(self, clock, plan_state, raw, start):
        tail = raw[:, start:].double()
        N = raw.shape[0]
        t = time.perf_counter()
        pred = self.model.predict(plan_state, tail)  # (N, h, 20)
        clock.dynamics += time.perf_counter() - t
        kp = pred[..., :18].reshape(N, -1, 9, 2)
        c, s, x, y = fit_pose(kp)  # (N, h)
        agent = pred[..., 18:20]
        viol = torch.zeros(N, dtype=torch.float64)
        margin = torch.zeros(N, dtype=torch.float64)
        if self.n:
            cen = self.cen  # (O, 2)
            p = agent[:, :, None, :]  # (N, h, 1, 2)
            if self.swept:
                a0 = torch.as_tensor(plan_state[38:40], dtype=torch.float64).expand(N, 1, 2)
                prev = torch.cat([a0, agent[:, :-1]], dim=1)[:, :, None, :]
                dd = p - prev
                len2 = (dd * dd).sum(-1)
                tt = ((cen - prev) * dd).sum(-1) / torch.where(len2 > 0, len2, torch.ones_like(len2))
                tt = torch.where(len2 > 0, tt.clamp(0.0, 1.0), torch.zeros_like(tt))
                q = prev + tt[..., None] * dd - cen
                da = torch.hypot(q[..., 0], q[..., 1]) - self.rad
            else:
                q = p - cen
                da = torch.hypot(q[..., 0], q[..., 1]) - self.rad
            da = da - self.r_agent
            # The disc centre in each predicted block frame, then the box signed distances.
            rx = cen[:, 0] - x[..., None]
            ry = cen[:, 1] - y[..., None]
            c3, s3 = c[..., None], s[..., None]
            bx, by = c3 * rx + s3 * ry, -s3 * rx + c3 * ry  # (N, h, O)
            qb = torch.stack([bx, by], dim=-1)[..., None, :]  # (N, h, O, 1, 2)
            mid, half = (T_LO + T_HI) / 2, (T_HI - T_LO) / 2
            e = (qb - mid).abs() - half  # (N, h, O, 2 boxes, 2)
            outside = torch.hypot(e[..., 0].clamp(min=0.0), e[..., 1].clamp(min=0.0))
            inner = torch.minimum(torch.maximum(e[..., 0], e[..., 1]), torch.zeros_like(outside))
            db = (outside + inner).amin(-1) - self.rad
            touched = ((da < 0) | (db < 0)).any(-1)
            viol = touched.sum(-1).double()
            margin = torch.clamp(self.margin - torch.minimum(da, db), min=0.0).sum((-1, -2))
        last = kp[:, -1]
        goal = torch.hypot(last[..., 0] - self.goal[:, 0], last[..., 1] - self.goal[:, 1]).mean(-1)
        return viol, margin, goal


# --------------------------------------------------------------------------------------------
# IPSO
# --------------------------------------------------------------------------------------------

class Ipso:
    def __init__(self, policy, task, settings, model=None):
        self.p, self.task, self.model = policy, task, model
        ip = settings.get("ipso", {})
        self.margin = settings.get("margin", 0.3 if task == "maze" else 10.0)
        self.swept = settings.get("swept_agent", False)
        self.threshold = ip.get("threshold", 0.0)
        self.w_align = ip.get("w_align", 1.0)
        self.w_env = ip.get("w_env", 10.0)
        self.w_margin = ip.get("w_margin", 1.0 if task == "maze" else 0.1)
        al = ip.get("alignment", {})
        self.level = al.get("noise_level", 0.01)
        self.draws = max(al.get("draws", 1), 1)
        self.common = al.get("common_noise", True)
        cem = ip.get("cem", {})
        self.pop = cem.get("population", 256)
        self.elites = cem.get("elites", 32)
        self.iters = max(cem.get("iterations", 5), 1)
        self.min_std = cem.get("min_std", 0.05)
        self.lower, self.upper = cem.get("lower", -1.0), cem.get("upper", 1.0)
        self.proposals = ip.get("proposals", 64)
        self.speeds = ip.get("speeds", [0.1, 0.15] if task == "maze" else [8.0, 15.0])
        self.rounds = ip.get("noise_rounds", 3)
        self.noise_std = ip.get("noise_std", 0.03 if task == "maze" else 3.0)
        self.samples = ip.get("policy_samples", 8)
        self.w_goal = 0.0  # extensions ignored: w_goal off
        ext = ip.get("extensions") or {}
        # As Extensions::names: which extensions the settings turn on (all ignored here).
        self.extensions_on = [name for name, on in [
            ("w_goal", ext.get("w_goal", 0) > 0),
            ("policy_variants", ext.get("policy_variants", 0) > 0),
            ("redirected_samples", ext.get("redirected_samples", 0) > 0),
            ("commit_replans", ext.get("commit_replans", 0) > 0),
            ("action_steps", ext.get("action_steps", 0) > 0),
            ("sample_pick = finish", ext.get("sample_pick", "first") == "finish"),
        ] if on]

    def cost_for(self, obstacles):
        if self.task == "maze":
            return MazeCost(obstacles, self.margin)
        return PushTCost(self.model, obstacles, self.margin, self.swept)

    def decide(self, obs, plan_state, cost, gen, clock):
        """One replan; returns (planned, best raw sequence)."""
        p = self.p
        start = p.To - 1
        t = time.perf_counter()
        seqs = p.sample(obs, self.samples, gen)
        clock.policy_draws += time.perf_counter() - t
        t = time.perf_counter()
        viol, _, _ = cost.evaluate(clock, plan_state, seqs[:1], start)
        clock.env_cost += time.perf_counter() - t
        if float(viol[0]) <= self.threshold:
            return False, seqs[0]
        return True, self.plan(obs, plan_state, cost, seqs, gen, clock)

    def alignment(self, cond, pop, gen):
        p = self.p
        k = p.sched.step_for_level(self.level)
        sa, sb = p.sched.coeffs(k)
        N = pop.shape[0]
        total = torch.zeros(N, dtype=torch.float64)
        for _ in range(self.draws):
            if self.common:
                noise = torch.randn(1, p.H, p.A, generator=gen).expand(N, p.H, p.A)
            else:
                noise = torch.randn(N, p.H, p.A, generator=gen)
            pert = pop + sb * noise
            e = p.eps(pert, k, cond)
            restored = (pert - sb * e) / sa
            total += (pop - restored).double().pow(2).sum((1, 2)).sqrt()
        return total / self.draws

    def plan(self, obs, plan_state, cost, draws, gen, clock):
        p = self.p
        start = p.To - 1
        cond = p.condition(obs)
        if self.task == "maze":
            props = radial_proposals(self.proposals, p.H, self.speeds, self.rounds, self.noise_std, gen)
        else:
            props = radial_targets(plan_state[38:40], self.proposals, p.H, self.speeds, self.rounds,
                                   self.noise_std, start, gen)
        seeds = torch.cat([props.float(), draws], dim=0)
        seeds = p.act_norm.normalize(seeds)

        def score(pop):
            raw = p.act_norm.unnormalize(pop)
            t = time.perf_counter()
            viol, margin, goal = cost.evaluate(clock, plan_state, raw, start)
            clock.env_cost += time.perf_counter() - t
            t = time.perf_counter()
            c = self.alignment(cond, pop, gen)
            clock.alignment += time.perf_counter() - t
            return self.w_align * c + self.w_env * viol + self.w_margin * margin + self.w_goal * goal

        costs = score(seeds)
        order = torch.argsort(costs, stable=True)
        elites = seeds[order[: max(self.elites, 1)]]
        mean, std = fit_gaussian(elites, self.min_std)
        d = p.H * p.A
        n_elite = min(max(self.elites, 1), max(self.pop, 1))
        best_cost, best = math.inf, None
        last = None
        for it in range(self.iters):
            rows = []
            if it == 0:
                rows.append(elites[: self.pop].reshape(-1, d).double().clamp(self.lower, self.upper).float())
            have = sum(r.shape[0] for r in rows)
            z = torch.randn(self.pop - have, d, generator=gen, dtype=torch.float64)
            rows.append((mean + std * z).clamp(self.lower, self.upper).float())
            pop = torch.cat(rows, dim=0)
            cs = score(pop.view(-1, p.H, p.A))
            order = torch.argsort(cs, stable=True)
            if float(cs[order[0]]) < best_cost:
                best_cost, best = float(cs[order[0]]), pop[order[0]].clone()
            el = pop[order[:n_elite]]
            mean, std = fit_gaussian(el, self.min_std)
            if it + 1 == self.iters:
                last = p.act_norm.unnormalize(el.view(-1, p.H, p.A))
        self.last_elites = last
        return p.act_norm.unnormalize(best.view(p.H, p.A))


def fit_gaussian(elites, min_std):
    e = elites.reshape(elites.shape[0], -1).double()
    mean = e.mean(0)
    std = ((e - mean) ** 2).mean(0).sqrt().clamp(min=min_std)
    return mean, std


# --------------------------------------------------------------------------------------------
# Checks
# --------------------------------------------------------------------------------------------

def check_io(policy, path):
    """Compare this script's DDIM with ipso's from the round-trip IO file of `ipso export
    lerobot --io` (raw observations split into environment_state + state, start noise, ipso's
    executed raw actions)."""
    from safetensors.torch import load_file

    io = load_file(path)
    state = io["state"]
    parts = [io["environment_state"], state] if "environment_state" in io else [state]
    obs = torch.cat(parts, dim=-1)  # (B, To, obs_dim)
    B = obs.shape[0]
    start = policy.To - 1
    worst, rel = 0.0, 0.0
    with torch.inference_mode():
        for b in range(B):
            cond = policy.condition(obs[b].reshape(-1))
            x = policy.sample_normalized(cond, 1, None, noise=io["noise"][b:b + 1])
            raw = policy.act_norm.unnormalize(x)[0, start:start + policy.action_steps]
            want = io["actions"][b]
            err = float((raw - want).abs().max())
            worst = max(worst, err)
            rel = max(rel, err / float(want.abs().max()))
    return {"file": path, "histories": B, "max_abs_error_raw": worst, "max_rel_error": rel}


def check_modules(policy, directory):
    """LeRobot's module against bench/torch_unet.py's, both on our weights (when both exist)."""
    if policy.module != "lerobot":
        return None
    sys.path.insert(0, HERE)
    from torch_unet import Unet1d

    u = policy.meta["unet"]
    ours = Unet1d(u["action_dim"], u["cond_dim"], u["down_dims"], u["kernel_size"], u["n_groups"],
                  u["step_embed_dim"])
    load_unet_weights(ours, os.path.join(directory, "model.safetensors"))
    ours.eval()
    g = torch.Generator().manual_seed(0)
    x = torch.randn(4, policy.H, policy.A, generator=g)
    c = torch.randn(1, policy.cond_dim, generator=g)
    with torch.inference_mode():
        a = policy.eps(x, 37, c)
        b = ours(x, torch.full((4,), 37.0), c.expand(4, -1))
    assert a.shape == x.shape
    return float((a - b).abs().max())


# --------------------------------------------------------------------------------------------
# Main
# --------------------------------------------------------------------------------------------

def quantile(v, q):
    if not v:
        return None
    v = sorted(v)
    i = min(max(math.ceil(q * len(v)), 1), len(v)) - 1
    return v[i]


def stat(v):
    return {"median_ms": statistics.median(v) if v else None, "p90_ms": quantile(v, 0.9), "n": len(v)}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--task", required=True, choices=["maze", "pusht"])
    ap.add_argument("--policy", required=True)
    ap.add_argument("--states", required=True)
    ap.add_argument("--settings", default="{}")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--dynamics", default="models/pusht_dynamics/full")
    ap.add_argument("--limit", type=int, default=None)
    ap.add_argument("--out", default=None)
    ap.add_argument("--module", choices=["auto", "lerobot", "ours"], default="auto")
    ap.add_argument("--check-io", default=None)
    ap.add_argument("--check-only", action="store_true")
    a = ap.parse_args()
    if a.repeats < 1:
        raise SystemExit("--repeats must be >= 1")
    torch.set_num_threads(a.threads)
    settings = json.loads(a.settings)
    policy = Policy(a.policy, a.module)
    checks = {"weights": policy.weights}
    diff = check_modules(policy, a.policy)
    if diff is not None:
        checks["lerobot_vs_torch_unet_max_abs"] = diff
    if a.check_io:
        checks["io"] = check_io(policy, a.check_io)
    print(f"checks: {json.dumps(checks)}", file=sys.stderr)
    if a.check_only:
        if a.out:
            open(a.out, "w").write(json.dumps({"checks": checks}, indent=1) + "\n")
        return
    if a.task == "pusht" and not os.path.isfile(os.path.join(a.dynamics, "config.json")):
        raise SystemExit(f"--dynamics {a.dynamics}: not a keypoint model directory (the `oracle` "
                         "simulator has no torch counterpart)")
    model = KeypointDynamics(a.dynamics) if a.task == "pusht" else None
    ipso = Ipso(policy, a.task, settings, model)
    f = json.load(open(a.states))
    if f.get("task") != a.task:
        raise SystemExit(f"{a.states} holds {f.get('task')!r} states, not {a.task!r}")
    states = f["states"][: a.limit] if a.limit else f["states"]
    print(f"torch: timing {len(states)} {a.task} replans x {a.repeats} repeats on "
          f"{torch.get_num_threads()} threads ({policy.module} U-Net)", file=sys.stderr)
    total, draws, align, dyn, g, rest, policy_calls = [], [], [], [], [], [], []
    not_planned = 0
    with torch.inference_mode():
        for i, s in enumerate(states):
            obs, ps = s["obs_history"], s["plan_state"]
            before = len(total)
            for rep in range(a.repeats + 1):
                cost = ipso.cost_for(s["obstacles"])
                gen = torch.Generator().manual_seed(i * 1000 + rep)
                clock = Clock()
                t0 = time.perf_counter()
                planned, _ = ipso.decide(obs, ps, cost, gen, clock)
                wall = time.perf_counter() - t0
                if rep == 0:
                    continue
                if planned:
                    ms = lambda x: x * 1e3  # noqa: E731
                    total.append(ms(wall))
                    draws.append(ms(clock.policy_draws))
                    align.append(ms(clock.alignment))
                    dyn.append(ms(clock.dynamics))
                    g.append(ms(max(clock.env_cost - clock.dynamics, 0.0)))
                    rest.append(ms(max(wall - clock.policy_draws - clock.alignment - clock.env_cost, 0.0)))
                else:
                    not_planned += 1
                free = ipso.cost_for([])
                gen = torch.Generator().manual_seed(i * 1000 + rep)
                clock = Clock()
                t0 = time.perf_counter()
                ipso.decide(obs, ps, free, gen, clock)
                policy_calls.append((time.perf_counter() - t0) * 1e3)
            done = len(total) - before
            last = f", last {total[-1]:.1f} ms" if done else ""
            print(f"  state {i}: {done} of {a.repeats} timed calls planned{last}", file=sys.stderr)
    notes = ("torch replan of the reference IPSO (extensions ignored); random numbers from torch's "
             "generator, so draws and plans differ from the Rust run; G computed vectorised over "
             "the population with the same per-step tests as the Rust cost")
    if a.task == "pusht":
        notes += ("; PushT G fits the T to the predicted keypoints by 2-D Procrustes and uses the "
                  "exact box signed distance of the disc centre in the block frame, as the Rust cost")
    if ipso.extensions_on:
        notes += f"; IGNORED extensions that --settings turns on: {', '.join(ipso.extensions_on)}"
        print(f"warning: extensions ignored: {ipso.extensions_on}", file=sys.stderr)
    report = {
        "torch": torch.__version__,
        "module": policy.module,
        "threads": torch.get_num_threads(),
        "task": a.task,
        "states": a.states,
        "states_timed": len(states),
        "repeats": a.repeats,
        "notes": notes,
        "checks": checks,
        "planned_call": stat(total),
        "phases": {"policy_draws": stat(draws), "alignment": stat(align), "dynamics": stat(dyn),
                   "g": stat(g), "rest": stat(rest)},
        "policy_call": stat(policy_calls),
        "calls_that_did_not_plan": not_planned,
    }
    fmt = lambda v: "-" if v is None else f"{v:9.1f}"  # noqa: E731
    print(f"torch ({policy.module}): {'':<26} {'median ms':>9} {'p90 ms':>9}", file=sys.stderr)
    rows = [("IPSO planned call", report["planned_call"])] + [
        (label, report["phases"][k]) for k, label in [
            ("policy_draws", "  policy draws"), ("alignment", "  C_pi forwards"),
            ("dynamics", "  dynamics rollouts"), ("g", "  G"), ("rest", "  CEM bookkeeping, rest")]
    ] + [("policy call (no obstacle)", report["policy_call"])]
    for name, v in rows:
        print(f"  {name:<26} {fmt(v['median_ms'])} {fmt(v['p90_ms'])}", file=sys.stderr)
    print(f"  calls that did not plan: {not_planned}", file=sys.stderr)
    text = json.dumps(report, indent=1)
    if a.out:
        open(a.out, "w").write(text + "\n")
    else:
        print(text)


if __name__ == "__main__":
    main()
