"""``make bench``: throughput ratios measured in one process (DESIGN §12). Never asserted in tests.

Prints, for the paper scenario: vehicle-steps per second at B = 1 and at a large batch and the per-episode cost
ratio; the batched vs filterpy KF backend ratio; GRU training time per epoch; and the end-to-end pipeline time.
Usage: python benchmarks/bench.py [--duration 300] [--batch 256] [--skip-pipeline]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import replace

import numpy as np

from uuvgrukf.config import Config, KFBackendKind
from uuvgrukf.estimators.base import Ideal
from uuvgrukf.estimators.kf_backends import make_backend
from uuvgrukf.kernels.kalman import transition_matrix
from uuvgrukf.runtime import apply_threads
from uuvgrukf.sim.params import build_params, initial_state, nominal_episodes
from uuvgrukf.sim.rollout import RolloutInputs, rollout


def timed(fn, repeat: int = 1) -> float:
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def rollout_seconds(cfg: Config, batch: int) -> tuple[float, int]:
    p = build_params(cfg, nominal_episodes(cfg, batch))
    eta0, eta_dot0 = initial_state(cfg, p)
    T, F = p.n_steps, p.n_vehicles - 1
    inputs = RolloutInputs(broadcast=np.zeros(T, bool), received=np.zeros((batch, T, F), bool))
    return timed(lambda: rollout(p, Ideal(), eta0, eta_dot0, inputs)), batch * T * p.n_vehicles


def kf_seconds(backend: str, rows: int, steps: int) -> float:
    rng = np.random.default_rng(0)
    A = transition_matrix(0.1)
    kf = make_backend(backend, A=A, Q=1e-4 * np.eye(10), transition="kinematic", dt=0.1)
    x = rng.normal(size=(rows, 2, 10)) * 0.1
    P = np.broadcast_to(0.01 * np.eye(10), (rows, 2, 10, 10)).copy()
    nu = np.tile([1.5, 0, 0, 0, 0.03], (rows, 2, 1))
    R = 1e-6 * np.eye(10)

    def go():
        xx, PP = x, P
        for k in range(steps):
            xx, PP = kf.predict(xx, PP, nu)
            if k % 40 == 0:
                xx, PP = kf.update(xx, PP, xx + 0.01, rng.random((rows, 2)) > 0.1, R)

    return timed(go)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=300.0, help="simulated seconds per rollout")
    ap.add_argument("--batch", type=int, default=256, help="the large batch size")
    ap.add_argument("--skip-pipeline", action="store_true", help="skip the end-to-end CLI pipeline timing")
    args = ap.parse_args()
    apply_threads(os.cpu_count() or 1)
    cfg = Config()
    cfg = replace(cfg, scenario=replace(cfg.scenario, duration_s=args.duration))
    print(f"uuvgrukf benchmarks (paper scenario, {args.duration:g} s, dt = {cfg.scenario.dt} s, N = 3 vehicles)")

    rollout_seconds(replace(cfg, scenario=replace(cfg.scenario, duration_s=10.0)), 1)  # warm-up
    s1, vs1 = rollout_seconds(cfg, 1)
    sb, vsb = rollout_seconds(cfg, args.batch)
    per_ep_1, per_ep_b = s1, sb / args.batch
    print(f"  rollout B=1:     {s1:7.2f} s  {vs1 / s1:12,.0f} vehicle-steps/s")
    print(f"  rollout B={args.batch}:   {sb:7.2f} s  {vsb / sb:12,.0f} vehicle-steps/s")
    print(f"  per-episode cost ratio B=1 / B={args.batch}: {per_ep_1 / per_ep_b:6.1f}x"
          f"  (1500-s episode at B=1: {s1 * 1500 / args.duration:.1f} s)")

    rows, steps = 4, 400
    tb, tf = kf_seconds(KFBackendKind.batched.value, rows, steps), kf_seconds(KFBackendKind.filterpy.value, rows, steps)
    print(f"  KF {rows}x2 filters, {steps} steps: batched {tb:.3f} s, filterpy {tf:.3f} s, ratio {tf / tb:.1f}x")

    from uuvgrukf.config import PathsConfig, TrainConfig
    from uuvgrukf.stages.generate import run_generate
    from uuvgrukf.stages.train import run_train

    with tempfile.TemporaryDirectory() as tmp:
        paths = PathsConfig(dataset=f"{tmp}/leader.parquet", model=f"{tmp}/gru.pt")
        c = replace(Config(), paths=paths, generate=replace(Config().generate, episodes=12),
                    train=replace(TrainConfig(), epochs=2))
        run_generate(c)
        t0 = time.perf_counter()
        card = run_train(c)
        t_train = time.perf_counter() - t0
        print(f"  GRU training (hidden 128, {card['n_train_windows']} windows, "
              f"{card['batches_per_epoch']} batches/epoch): {t_train / 2:.2f} s per epoch (2 epochs, incl. setup)")

    if not args.skip_pipeline:
        with tempfile.TemporaryDirectory() as tmp:
            cli = [sys.executable, "-c", "from uuvgrukf.cli import main; main()"]
            t0 = time.perf_counter()
            for stage in (["generate"], ["train"], ["evaluate", "hydra.run.dir=run"]):
                subprocess.run([*cli, *stage, "debug=tiny"], cwd=tmp, check=True, capture_output=True)
            t_tiny = time.perf_counter() - t0
            t0 = time.perf_counter()
            subprocess.run([*cli, "evaluate", "evaluate.estimators=[ideal]", "evaluate.episodes=1",
                            "hydra.run.dir=ideal"], cwd=tmp, check=True, capture_output=True)
            t_ideal = time.perf_counter() - t0
        print(f"  pipeline debug=tiny (generate + train + evaluate, 3 processes): {t_tiny:.1f} s")
        print(f"  default ideal evaluate, 1 episode x 1500 s (CLI, incl. start-up and writing): {t_ideal:.1f} s")


if __name__ == "__main__":
    main()
