"""``make bench``: the targets of issue 22, each with its measured value, against baselines measured in the same
process. Never asserted; it prints and (``--json``) records.

The paper scenario (the default config: N = 3 vehicles, Bernoulli loss at channel.loss_rate), in order:

1. the ceiling reference (``benchmarks/ceiling.py``: the same physics as a minimal scalar numba loop) against the
   package's compiled rollout with the ideal estimator on the same inputs: the largest relative deviation of the
   final states and of the streamed errors (it must be rounding: a term missing from either loop would show);
2. one thread, best of ``--reps`` alternating timed runs per case: vehicle-steps per second of the package's
   rollout (metrics streamed, no record) with the ideal estimator, the paper's five estimators and the IMM, and of
   the ceiling (ideal, with and without its minimal stream) at the same number of rows;
3. two threads against one at B = 256 and 1024 (ideal, and the paper's five);
4. the compile of the default configuration (``evaluate.estimators``), each in a fresh process: cold (an empty
   ``NUMBA_CACHE_DIR``) and from that cache: the ``compile_s`` the package reports and the process's wall time;
5. the default ``uuvgrukf evaluate`` (20 episodes x 5 estimators x 1500 s) as a user runs it: wall and peak RSS
   (needs the trained GRU at data/models/gru.pt, which ``make demo`` makes);
6. the fast test suite's wall time (``pytest -m "not slow"``; ``--skip-suite`` skips it, ``--quick`` too);
7. for reference, the numpy loop against the compiled one (ideal and the paper's five, B <= 256).

Then the table: target | measured | threshold | met/missed. The GRU rows use the trained model when
data/models/gru.pt exists, else a linear-extrapolation stand-in (``Extrapolating``; the header says which).

Usage: python benchmarks/bench.py [--duration 200] [--reps 3] [--skip-evaluate] [--skip-suite] [--quick] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import ceiling  # benchmarks/ceiling.py, beside this file
import numpy as np

from uuvgrukf.analysis.stream import stream_spec
from uuvgrukf.config import PAPER_ESTIMATORS, Config, KalmanConfig
from uuvgrukf.estimators.registry import build_estimator
from uuvgrukf.kernels import channel
from uuvgrukf.runtime import apply_threads, default_threads
from uuvgrukf.sim.params import build_params, initial_state, nominal_episodes
from uuvgrukf.sim.rollout import RolloutInputs, rollout
from uuvgrukf.state import expand_groups

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "data" / "models" / "gru.pt"
START = time.perf_counter()


class Extrapolating:
    """Stand-in for the GRU when no trained model exists: linear extrapolation of the last two samples."""

    history_length = 3
    r_gru = expand_groups(KalmanConfig().r_gru_floor)

    def predict(self, histories: np.ndarray) -> np.ndarray:
        return 2.0 * histories[:, -1] - histories[:, -2]


def progress(msg: str) -> None:
    print(f"  [{time.perf_counter() - START:6.0f} s] {msg}", flush=True)


def machine() -> str:
    cpu = "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import numba

    return (f"{cpu}, {os.cpu_count()} CPUs ({default_threads()} physical cores for this process); Python "
            f"{platform.python_version()}, numpy {np.__version__}, numba {numba.__version__}")


_threads_now = [0]


def set_threads(n: int) -> None:
    """The package's loop threads (``runtime.loop_threads`` reads what ``apply_threads`` set) and numba's."""
    import numba

    if _threads_now[0] != n:
        apply_threads(n)
        numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))
        _threads_now[0] = n


# ---------------------------------------------------------------- timed cases

@dataclass
class Case:
    """One timed run: ``run()`` simulates ``vehicle_steps`` vehicle-steps (inputs built beforehand)."""

    label: str
    batch: int
    vehicle_steps: int
    run: Callable[[], object]
    threads: int = 1  # the loop's threads for this run


def scenario(cfg: Config, batch: int, names: list[str]):
    """Params, initial state and inputs for ``batch`` rows shared by the estimators of ``names`` (as evaluate
    lays them out: estimator i on rows i * per ... + per), loss masks drawn once."""
    per = max(1, batch // len(names))
    p = build_params(cfg, nominal_episodes(cfg, per), repeat=len(names))
    eta0, eta_dot0 = initial_state(cfg, p)
    B, T, F = p.batch, p.n_steps, p.n_vehicles - 1
    broadcast = channel.broadcast_steps(T, cfg.scenario.dt, cfg.channel.broadcast_period_s)
    lost = channel.bernoulli_lost(np.random.default_rng(0), (B, int(broadcast.sum()), F), cfg.channel.loss_rate)
    inputs = RolloutInputs(broadcast=broadcast, received=channel.received_mask(broadcast, lost))
    return p, eta0, eta_dot0, inputs, per


def package_case(cfg: Config, batch: int, names: list[str], predictor, backend: str = "numba",
                 label: str | None = None, share: bool = True) -> Case:
    """The package's rollout (streaming metrics, no per-step record) of ``names`` on about ``batch`` rows.
    ``share=False``: every row simulates its own leader, as the ceiling does (``uuvgrukf.sim.fast.SHARE_LEADER``;
    the paper scenario's episodes all have the same leader, which the package otherwise simulates once)."""
    p, eta0, eta_dot0, inputs, per = scenario(cfg, batch, names)
    est = build_estimator(cfg, names, per, predictor)
    spec = stream_spec(cfg, p, names, per)
    none = np.zeros(0, np.int64)
    from uuvgrukf.sim import fast

    def run():
        before = getattr(fast, "SHARE_LEADER", None)
        if before is not None:
            fast.SHARE_LEADER = share
        try:
            return rollout(p, est, eta0, eta_dot0, inputs, backend=backend, save_rows=none, stream=spec)
        finally:
            if before is not None:
                fast.SHARE_LEADER = before

    return Case(label or "+".join(names), p.batch, p.batch * p.n_steps * p.n_vehicles, run)


def ceiling_case(cfg: Config, batch: int, stream: bool = True) -> Case:
    """The ceiling loop (ideal estimator) on ``batch`` rows of the same scenario."""
    p, eta0, eta_dot0, _, _ = scenario(cfg, batch, ["ideal"])
    args = ceiling.pack(p, eta0, eta_dot0, stream, cfg.metrics.t0_s)
    return Case(f"ceiling{'' if stream else ' (no stream)'}", p.batch, p.batch * p.n_steps * p.n_vehicles,
                lambda: ceiling.simulate(*args))


def best_rates(cases: list[Case], reps: int) -> list[float]:
    """Vehicle-steps per second of each case, best of ``reps`` rounds that run every case once in turn (so that
    a change in the machine's load falls on all of them), each on its own thread count; back to one thread after."""
    best = [0.0] * len(cases)
    for _ in range(reps):
        for i, c in enumerate(cases):
            set_threads(c.threads)
            t0 = time.perf_counter()
            c.run()
            best[i] = max(best[i], c.vehicle_steps / (time.perf_counter() - t0))
    set_threads(1)
    return best


# ---------------------------------------------------------------- sections

def relative_deviation(a: np.ndarray, ref: np.ndarray) -> float:
    """max |a - ref| over the array's scale max |ref| (0 for two zero arrays)."""
    scale = float(np.abs(ref).max())
    return float(np.abs(a - ref).max() / scale) if scale > 0 else float(np.abs(a).max())


def ceiling_equality(cfg: Config, batch: int) -> dict[str, float]:
    """The ceiling's final (eta, eta_dot) and streamed errors against the package's ideal rollout on the same
    inputs: the largest relative deviation of each."""
    p, eta0, eta_dot0, inputs, per = scenario(cfg, batch, ["ideal"])
    rec = rollout(p, build_estimator(cfg, ["ideal"], per, None), eta0, eta_dot0, inputs, backend="numba",
                  stream=stream_spec(cfg, p, ["ideal"], per))
    eta, eta_dot, sumsq, maxabs = ceiling.run(p, eta0, eta_dot0, True, cfg.metrics.t0_s)
    n_after = int((np.arange(p.n_steps) * p.dt >= cfg.metrics.t0_s - 1e-9).sum())
    out = {"eta": relative_deviation(eta, rec.eta[:, -1]), "eta_dot": relative_deviation(eta_dot, rec.eta_dot[:, -1])}
    if n_after:
        out["rmse"] = relative_deviation(np.sqrt(sumsq / n_after), rec.metrics["rmse"])
        out["max_abs_after"] = relative_deviation(maxabs, rec.metrics["max_abs_after"])
    return out


PROBE = """
import json, time
t0 = time.perf_counter()
from dataclasses import replace
import numpy as np
from uuvgrukf.config import Config, KalmanConfig
from uuvgrukf.stages.evaluate import simulate
from uuvgrukf.state import expand_groups
class Extrapolating:
    history_length = 3
    r_gru = expand_groups(KalmanConfig().r_gru_floor)
    def predict(self, h):
        return 2.0 * h[:, -1] - h[:, -2]
c = Config()
c = replace(c, scenario=replace(c.scenario, duration_s={duration}),
            evaluate=replace(c.evaluate, episodes=1, progress=False))
rec = simulate(c, show_progress=False, predictor=None if {trained} else Extrapolating())[0]
print(json.dumps({{"compile_s": rec.compile_s, "in_process_s": time.perf_counter() - t0,
                  "estimators": list(c.evaluate.estimators)}}))
"""


def fresh_process_compile(cache_dir: str, trained: bool, duration: float = 2.0) -> dict:
    """The default configuration's compile (or cache load) in a new process with ``NUMBA_CACHE_DIR=cache_dir``:
    the package's ``compile_s``, the in-process time and the process's wall time."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", PROBE.format(duration=duration, trained=trained)], env=env,
                         cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if out.returncode != 0:
        lines = [s for s in out.stderr.strip().splitlines() if s.strip()]
        return {"error": f"exit {out.returncode}: {lines[-1] if lines else ''}", "wall_s": wall}
    return {**json.loads(out.stdout.strip().splitlines()[-1]), "wall_s": wall}


def evaluate_run(tmp: str, *overrides: str) -> tuple[float, dict | None, str]:
    """(wall seconds of the CLI process, its summary.json or None, the error line of a failed run) for
    ``uuvgrukf evaluate`` with ``overrides``."""
    run_dir = Path(tmp) / f"run{len(list(Path(tmp).glob('run*')))}"
    cli = [sys.executable, "-c", "from uuvgrukf.cli import main; main()", "evaluate", f"hydra.run.dir={run_dir}",
           "evaluate.progress=false", f"paths.model={MODEL}", *overrides]
    t0 = time.perf_counter()
    out = subprocess.run(cli, cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if out.returncode != 0:
        lines = [s for s in (out.stderr + out.stdout).strip().splitlines() if s.strip()]
        return wall, None, f"exit {out.returncode}: {lines[-1] if lines else ''}"
    return wall, json.loads((run_dir / "summary.json").read_text()), ""


def suite_time() -> tuple[float, str, int]:
    """(wall seconds, pytest's last line, exit status) of the fast suite in a subprocess."""
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "pytest", "-q", "-m", "not slow", "-p", "no:cacheprovider"],
                         cwd=ROOT, capture_output=True, text=True)
    lines = [s for s in out.stdout.strip().splitlines() if s.strip()]
    return time.perf_counter() - t0, lines[-1] if lines else "", out.returncode


# ---------------------------------------------------------------- the table

@dataclass
class Target:
    name: str
    measured: float | None  # None: not measured (``note`` says why)
    threshold: float | None  # None: for the record only
    at_least: bool  # True: measured >= threshold; False: measured <= threshold
    unit: str = ""
    note: str = ""

    def status(self) -> str:
        if self.measured is None:
            return self.note or "not measured"
        if self.threshold is None:
            return "record"
        ok = self.measured >= self.threshold if self.at_least else self.measured <= self.threshold
        return ("met" if ok else "missed") + (f" ({self.note})" if self.note else "")

    def cells(self) -> tuple[str, str, str]:
        fmt = (lambda v: f"{v:.2e}") if self.unit == "rel" else (lambda v: f"{v:.3g}{self.unit}")
        measured = "-" if self.measured is None else fmt(self.measured)
        threshold = "-" if self.threshold is None else ("≥ " if self.at_least else "≤ ") + fmt(self.threshold)
        return measured, threshold, self.status()


def print_table(targets: list[Target]) -> None:
    rows = [(t.name, *t.cells()) for t in targets]
    w = [max(len(r[i]) for r in [("target", "measured", "threshold", "")] + rows) for i in range(4)]
    print(f"\n{'target':<{w[0]}} | {'measured':>{w[1]}} | {'threshold':>{w[2]}} | met/missed")
    print(f"{'-' * w[0]}-+-{'-' * w[1]}-+-{'-' * w[2]}-+-{'-' * 10}")
    for r in rows:
        print(f"{r[0]:<{w[0]}} | {r[1]:>{w[1]}} | {r[2]:>{w[2]}} | {r[3]}")
    met = sum(t.status().startswith("met") for t in targets)
    missed = sum(t.status().startswith("missed") for t in targets)
    print(f"\n{met} met, {missed} missed, {len(targets) - met - missed} recorded or not measured")


# ---------------------------------------------------------------- main

def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=None, help="simulated seconds per timed rollout (200)")
    ap.add_argument("--reps", type=int, default=None, help="alternating rounds per case, the best kept (3)")
    ap.add_argument("--skip-evaluate", action="store_true", help="skip the default-evaluate timing")
    ap.add_argument("--skip-suite", action="store_true", help="do not time the fast test suite (5 minutes)")
    ap.add_argument("--quick", action="store_true", help="tiny sizes: a smoke check of every section")
    ap.add_argument("--json", type=Path, default=None, help="write every measured number to this file")
    args = ap.parse_args()
    quick = args.quick
    duration = args.duration or (20.0 if quick else 200.0)
    reps = args.reps or (2 if quick else 3)
    batches = (1, 16) if quick else (1, 16, 256, 1024)
    thread_batches = (64,) if quick else (256, 1024)
    numpy_batches = (1, 16) if quick else (1, 16, 256)

    cfg = Config()
    cfg = replace(cfg, scenario=replace(cfg.scenario, duration_s=duration))
    trained = MODEL.exists()
    predictor, which = Extrapolating(), "a linear-extrapolation stand-in (no trained model at data/models/gru.pt)"
    if trained:
        from uuvgrukf.stages.evaluate import load_predictor_for

        predictor, which = load_predictor_for(cfg), f"the trained GRU at {MODEL.relative_to(ROOT)}"
    five = list(PAPER_ESTIMATORS)
    print(f"uuvgrukf benchmarks (issue 22) on {machine()}")
    note = "; --quick: tiny sizes, not the targets' own" if quick else ""
    print(f"paper scenario, {duration:g} s per timed rollout ({cfg.scenario.n_steps} steps of {cfg.scenario.dt} s), "
          f"N = 3 vehicles, loss {cfg.channel.loss_rate} Bernoulli; best of {reps} alternating runs; GRU rows use "
          f"{which}{note}\n", flush=True)
    record: dict = {"machine": machine(), "duration_s": duration, "reps": reps, "quick": quick, "gru": which}
    targets: list[Target] = []

    set_threads(1)
    progress("compiling or loading the package's kernel and the ceiling loop")
    warm = replace(cfg, scenario=replace(cfg.scenario, duration_s=min(duration, 20.0)))
    for names in (["ideal"], five, ["imm"]):
        package_case(warm, 5, names, predictor).run()
    ceiling_case(warm, 2).run()
    ceiling_case(warm, 2, stream=False).run()

    # 1. equality
    eq_batch = 2 if quick else 16
    progress(f"1. the ceiling against the package's ideal rollout, B = {eq_batch}")
    dev = ceiling_equality(cfg, eq_batch)
    record["ceiling_deviation"] = dev
    print("1. ceiling vs package (ideal), largest relative deviation: "
          + ", ".join(f"{k} {v:.2e}" for k, v in dev.items()) + "\n", flush=True)
    targets.append(Target("ceiling equals the package (final states, stream)", max(dev.values()), 1e-9, False,
                          "rel"))

    # 2. one thread
    print("2. one thread: vehicle-steps/s [ratio to the ceiling at the same B]", flush=True)
    rates: dict = {}
    for batch in batches:
        cases = [package_case(cfg, batch, ["ideal"], predictor, label="ideal"),
                 package_case(cfg, max(batch, len(five)), five, predictor, label="paper five"),
                 package_case(cfg, batch, ["imm"], predictor, label="imm")]
        ceilings = {}
        for c in cases:
            if c.batch not in ceilings:
                ceilings[c.batch] = ceiling_case(cfg, c.batch)
        extra = [ceiling_case(cfg, batch, stream=False),
                 package_case(cfg, batch, ["ideal"], predictor, label="ideal, a leader per row", share=False)]
        timed = cases + list(ceilings.values()) + extra
        progress(f"   B = {batch}: {', '.join(f'{c.label} (B={c.batch})' for c in timed)}")
        r = dict(zip((f"{c.label}@{c.batch}" for c in timed), best_rates(timed, reps), strict=True))
        rates[batch] = r
        ceil = r[f"ceiling@{batch}"]
        print(f"   B = {batch:>4}: ceiling {ceil:>11,.0f} (no stream {r[f'ceiling (no stream)@{batch}']:>11,.0f})",
              flush=True)
        for c, thr in zip(cases, (0.9, 0.6, 0.45), strict=True):
            rate = r[f"{c.label}@{c.batch}"]
            ratio = rate / r[f"ceiling@{c.batch}"]
            print(f"      {c.label:<11} B = {c.batch:>4} {rate:>11,.0f}  {ratio:5.2f}x", flush=True)
            what = "ideal + stream" if c.label == "ideal" else c.label
            targets.append(Target(f"{what}, 1 thread, B = {c.batch}: package / ceiling", ratio, thr, True, "x"))
        own = r[f"ideal, a leader per row@{batch}"]
        print(f"      {'ideal, a leader per row':<11} B = {batch:>4} {own:>11,.0f}  {own / ceil:5.2f}x", flush=True)
        targets.append(Target(f"ideal + stream, a leader per row, B = {batch}: package / ceiling", own / ceil, None,
                              True, "x"))
    record["one_thread"] = {str(k): v for k, v in rates.items()}

    # 3. two threads
    print("\n3. two threads against one (vehicle-steps/s)", flush=True)
    threads = {}
    for batch in thread_batches:
        pair = [package_case(cfg, batch, ["ideal"], predictor, label="ideal"),
                package_case(cfg, batch, five, predictor, label="paper five")]
        cases = [replace(c, threads=n) for c in pair for n in (1, 2)]
        progress(f"   B = {batch}")
        r = best_rates(cases, reps)
        for name, one, two, b in (("ideal", r[0], r[1], pair[0].batch), ("paper five", r[2], r[3], pair[1].batch)):
            threads[f"{name}@{b}"] = {"one": one, "two": two}
            print(f"   {name:<11} B = {b:>4}: 1 thread {one:>11,.0f}  2 threads {two:>11,.0f}  {two / one:5.2f}x",
                  flush=True)
            targets.append(Target(f"{name}, B = {b}: 2 threads / 1 thread", two / one, 1.8, True, "x"))
    record["two_threads"] = threads

    # 4. compile
    print("\n4. compile of the default configuration (evaluate.estimators), a fresh process each", flush=True)
    with tempfile.TemporaryDirectory() as cache:
        progress("   cold (empty NUMBA_CACHE_DIR)")
        cold = fresh_process_compile(cache, trained)
        progress("   from that cache")
        cached = fresh_process_compile(cache, trained)
    record["compile"] = {"cold": cold, "cached": cached}
    for label, r in (("cold", cold), ("cached", cached)):
        if "error" in r:
            print(f"   {label:<7} failed: {r['error']}", flush=True)
            continue
        print(f"   {label:<7} compile_s {r['compile_s']:6.2f} s   in process {r['in_process_s']:6.2f} s   process wall "
              f"{r['wall_s']:6.2f} s   ({', '.join(r['estimators'])})", flush=True)
    for label, r, limit in (("cold compile", cold, 10.0), ("compile from the cache", cached, 0.4)):
        note = "failed" if "error" in r else ""
        targets += [Target(f"{label} (compile_s)", r.get("compile_s"), limit, False, " s", note),
                    Target(f"{label}, process wall", None if note else r["wall_s"], None, False, " s", note)]

    # 5. default evaluate
    why = ("skipped (--skip-evaluate)" if args.skip_evaluate else
           None if trained else "skipped: no data/models/gru.pt (make demo, or uuvgrukf generate && uuvgrukf train)")
    print("\n5. default uuvgrukf evaluate (20 episodes x 5 estimators x 1500 s, CLI process)", flush=True)
    if why is None:
        progress("   running")
        with tempfile.TemporaryDirectory() as tmp:
            wall, s, error = evaluate_run(tmp)
        if s is None:
            why = f"failed: {error}"
    if why is None:
        t = s["timing"]
        record["evaluate"] = {"wall_s": wall, "peak_rss_mb": s["peak_rss_mb"], "threads": s.get("threads"),
                              "timing": t}
        print(f"   wall {wall:6.2f} s (in process {t['wall_s']:5.2f} s: rollout {t['rollout_s']:5.2f} s, compile/load "
              f"{t['compile_s']:4.2f} s), {s.get('threads')} threads, peak RSS {s['peak_rss_mb']:6.0f} MB", flush=True)
        targets += [Target("default evaluate wall (2 cores)", wall, 5.0, False, " s"),
                    Target("default evaluate peak RSS", s["peak_rss_mb"], 500.0, False, " MB")]
    else:
        print(f"   {why}", flush=True)
        record["evaluate"] = {"skipped": why}
        targets += [Target("default evaluate wall (2 cores)", None, 5.0, False, " s", why.split(":")[0]),
                    Target("default evaluate peak RSS", None, 500.0, False, " MB", why.split(":")[0])]

    # 6. the fast suite
    print("\n6. the fast test suite", flush=True)
    if not (args.skip_suite or quick):
        progress("   pytest -q -m 'not slow' -p no:cacheprovider")
        wall, last, rc = suite_time()
        record["suite"] = {"wall_s": wall, "summary": last, "returncode": rc}
        print(f"   {wall:6.1f} s: {last}", flush=True)
        targets.append(Target("fast test suite", wall, 240.0, False, " s",
                              note="" if rc == 0 else f"failed ({last})"))
    else:
        why = "not measured (--quick)" if quick else "not measured (--skip-suite)"
        print(f"   {why}", flush=True)
        targets.append(Target("fast test suite", None, 240.0, False, " s", why))

    # 7. numpy reference
    print("\n7. the numpy loop against the compiled one, one thread (vehicle-steps/s, for reference)", flush=True)
    short = replace(cfg, scenario=replace(cfg.scenario, duration_s=min(duration, 100.0)))
    numpy_rates = {}
    for names, label in ((["ideal"], "ideal"), (five, "paper five")):
        for batch in numpy_batches:
            case = package_case(short, max(batch, len(names)), names, predictor, backend="numpy")
            b = case.batch
            progress(f"   {label}, B = {b}")
            slow = best_rates([case], 1)[0]
            fast = rates[batch][f"{label}@{b}"]
            numpy_rates[f"{label}@{b}"] = {"numpy": slow, "numba": fast}
            print(f"   {label:<11} B = {b:>4}: numpy {slow:>11,.0f}  numba {fast:>11,.0f}  {fast / slow:6.1f}x",
                  flush=True)
            targets.append(Target(f"{label}, B = {b}: numba / numpy", fast / slow, None, True, "x"))
    record["numpy"] = numpy_rates

    print_table(targets)
    record["targets"] = [{"target": t.name, "measured": t.measured, "threshold": t.threshold,
                          "at_least": t.at_least, "status": t.status()} for t in targets]
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(record, indent=1))
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
