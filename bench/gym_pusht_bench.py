"""Time the gym-pusht reference environment (pymunk) on one core, beside `ipso bench pusht`.

Same protocol as the Rust bench: uniformly random target positions in [0, 512]^2, a reset every
300 steps (seeds 0, 1, ...), state observations and 96 x 96 image ("pixels") observations.

    pip install gym-pusht
    python bench/gym_pusht_bench.py --steps 3000 --out runs/bench_gym_pusht.json
"""

import argparse
import json
import os
import time
import warnings

warnings.filterwarnings("ignore")
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import numpy as np  # noqa: E402
from gym_pusht.envs.pusht import PushTEnv  # noqa: E402


def time_steps(obs_type: str, steps: int, episode_len: int) -> float:
    """Env steps per second for one observation type."""
    env = PushTEnv(obs_type=obs_type, observation_width=96, observation_height=96)
    rng = np.random.default_rng(0)
    seed = 0
    t0 = time.perf_counter()
    for i in range(steps):
        if i % episode_len == 0:
            env.reset(seed=seed)
            seed += 1
        env.step(rng.uniform(0.0, 512.0, size=2))
    secs = time.perf_counter() - t0
    env.close()
    return steps / secs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--episode-len", type=int, default=300)
    ap.add_argument("--out", default="runs/bench_gym_pusht.json")
    a = ap.parse_args()
    state = time_steps("state", a.steps, a.episode_len)
    print(f"gym-pusht state obs: {state:.0f} env steps/s ({a.steps} steps)")
    image = time_steps("pixels", a.steps, a.episode_len)
    print(f"gym-pusht image obs: {image:.0f} env steps/s ({a.steps} steps)")
    os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
    with open(a.out, "w") as f:
        json.dump(
            {"steps": a.steps, "episode_len": a.episode_len,
             "state_steps_per_s": state, "image_steps_per_s": image},
            f, indent=2,
        )
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
