#!/usr/bin/env python3
"""Sweep one method's settings on tuning seeds with the ipso CLI, and record the counts.

Each setting is a list of `--set KEY=VALUE` overrides; every (setting, seed, protocol) runs
`ipso eval TASK --method M --seed S --obstacles P --trials N --set ...` into its own folder
under runs/sweeps/NAME/ (so a sweep resumes), and the pooled successes with their 95 % Wilson
intervals go to docs/sweeps/NAME.json and NAME.md. With --plot X, a PNG of success against the
value of the override X (matplotlib) goes to docs/figures/sweep_NAME.png.

  python3 scripts/sweep.py guided_maze --task maze --method guided --seeds 7,8 \
      --obstacles horizon,policy-path --grid guided.step_size=0.002,0.01 guided.grad_steps=5,10

Tune on seeds 5-8 only (docs/protocol.md).
"""

import argparse
import itertools
import json
import math
import os
import subprocess
import sys

Z = 1.959963984540054


def wilson(k, n):
    """95 % Wilson interval of k/n, as counts of n."""
    if n == 0:
        return (0.0, 0.0)
    p = k / n
    z2 = Z * Z
    c = (p + z2 / (2 * n)) / (1 + z2 / n)
    h = Z / (1 + z2 / n) * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    return (max(0.0, c - h) * n, min(1.0, c + h) * n)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("name")
    ap.add_argument("--task", choices=["maze", "pusht"], required=True)
    ap.add_argument("--method", required=True)
    ap.add_argument("--seeds", required=True, help="tuning seeds, e.g. 7,8")
    ap.add_argument("--obstacles", default=None, help="comma-separated protocols")
    ap.add_argument("--trials", type=int, default=None)
    ap.add_argument("--grid", nargs="+", required=True, help="KEY=V1,V2,... (the product is swept)")
    ap.add_argument("--extra", nargs="*", default=[], help="further CLI arguments for every run")
    ap.add_argument("--ipso", default=os.environ.get("IPSO", "target/release/ipso"))
    ap.add_argument("--plot", default=None, help="override key for the x axis of a PNG")
    a = ap.parse_args()

    seeds = [int(s) for s in a.seeds.split(",")]
    if a.task == "maze":
        protocols = (a.obstacles or "policy-path").split(",")
        trials = a.trials or 33
    else:
        protocols = (a.obstacles or "sampled").split(",")
        trials = a.trials or 60
    for s in seeds:
        if not 5 <= s <= 8:
            sys.exit(f"seed {s}: sweeps tune on seeds 5-8 only")
    axes = []
    for g in a.grid:
        key, _, values = g.partition("=")
        if not values:
            sys.exit(f"--grid {g}: use KEY=V1,V2,...")
        axes.append([(key, v) for v in values.split(",")])
    rows = []
    for combo in itertools.product(*axes):
        label = " ".join(f"{k}={v}" for k, v in combo)
        row = {"settings": dict(combo), "label": label, "by_protocol": {}}
        for p in protocols:
            k = n = 0
            for s in seeds:
                tag = "_".join(f"{key.split('.')[-1]}{v}" for key, v in combo)
                out = f"runs/sweeps/{a.name}/{tag}-{p}-s{s}"
                cmd = [a.ipso, "eval", a.task, "--method", a.method, "--seed", str(s),
                       "--obstacles", p, "--trials", str(trials), "--out", out]
                for key, v in combo:
                    cmd += ["--set", f"{key}={v}"]
                cmd += a.extra
                r = subprocess.run(cmd, capture_output=True, text=True)
                if r.returncode != 0:
                    sys.exit(f"{' '.join(cmd)}\n{r.stderr[-2000:]}")
                summary = json.load(open(os.path.join(out, "summary.json")))
                k += summary["successes"]
                n += summary["trials"]
            lo, hi = wilson(k, n)
            row["by_protocol"][p] = {"successes": k, "trials": n, "interval95": [lo, hi]}
            print(f"{label:50s} {p:12s} {k:3d}/{n} [{lo:.1f}, {hi:.1f}]", flush=True)
        row["successes"] = sum(v["successes"] for v in row["by_protocol"].values())
        row["trials"] = sum(v["trials"] for v in row["by_protocol"].values())
        rows.append(row)
    best = max(rows, key=lambda r: r["successes"])
    result = {"name": a.name, "task": a.task, "method": a.method, "seeds": seeds,
              "trials_per_seed": trials, "protocols": protocols, "extra": a.extra,
              "rows": rows, "best": best["label"]}
    os.makedirs("docs/sweeps", exist_ok=True)
    with open(f"docs/sweeps/{a.name}.json", "w") as f:
        json.dump(result, f, indent=1)
    with open(f"docs/sweeps/{a.name}.md", "w") as f:
        f.write(f"# Sweep {a.name}: {a.task} {a.method}, seeds {a.seeds}, {trials} trials each\n\n")
        f.write(f"Made by `python3 scripts/sweep.py {' '.join(sys.argv[1:])}`.\n\n")
        f.write("| setting | " + " | ".join(protocols) + " | all |\n|---|" + "---|" * (len(protocols) + 1) + "\n")
        for r in rows:
            cells = []
            for p in protocols:
                v = r["by_protocol"][p]
                lo, hi = v["interval95"]
                cells.append(f"{v['successes']}/{v['trials']} [{lo:.1f}, {hi:.1f}]")
            mark = " (best)" if r is best else ""
            f.write(f"| {r['label']}{mark} | " + " | ".join(cells) + f" | {r['successes']}/{r['trials']} |\n")
    print(f"best: {best['label']} ({best['successes']}/{best['trials']}); docs/sweeps/{a.name}.md")
    if a.plot:
        plot(a, rows, protocols)


def plot(a, rows, protocols):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.6), dpi=110)
    for p in protocols:
        xs, ys, lo, hi = [], [], [], []
        for r in rows:
            v = r["by_protocol"][p]
            x = float(r["settings"][a.plot])
            n = v["trials"]
            xs.append(x)
            ys.append(v["successes"] / n)
            lo.append(v["successes"] / n - v["interval95"][0] / n)
            hi.append(v["interval95"][1] / n - v["successes"] / n)
        ax.errorbar(xs, ys, yerr=[lo, hi], marker="o", capsize=3, label=p)
    ax.set_xscale("log")
    ax.set_xlabel(a.plot)
    ax.set_ylabel("success rate (95 % interval)")
    ax.set_ylim(0, 1)
    ax.set_title(f"{a.task}: {a.method}, seeds {a.seeds}")
    ax.legend()
    fig.tight_layout()
    os.makedirs("docs/figures", exist_ok=True)
    fig.savefig(f"docs/figures/sweep_{a.name}.png")
    print(f"plot: docs/figures/sweep_{a.name}.png")


if __name__ == "__main__":
    main()
