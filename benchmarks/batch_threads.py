"""Wall time of a recognition batch on 2 workers with the native libraries' own thread pools
(each library uses every core, as without ``av_drake.batch.runner.WORKER_THREAD_VARIABLES``)
and with the runner's single-threaded workers, side by side, and whether the runs agree.

    .venv/bin/python benchmarks/batch_threads.py [--workers 2] [--only soup_can bean_can ...]

The recognizer of the built-in set is trained first if it is not cached (not timed).
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from av_drake.batch.runner import WORKER_THREAD_VARIABLES

KEYS = ("success", "time_to_95", "final_guess", "final_p_best", "steps_past_bound", "sim_time")


def batch(out, only, angles, workers, env):
    cmd = [sys.executable, "-m", "av_drake.cli", "experiments", "recognition", "--out", str(out),
           "--methods", "nn_esc", "--angles", *map(str, angles), "--only", *only,
           "--conditions", "no-occlusion", "--workers", str(workers), "--no-progress"]
    t0 = time.perf_counter()
    subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0, {r["run_id"]: r for r in map(json.loads, (out / "results.jsonl").open())}


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--angles", type=float, nargs="+", default=[0, 60])
    p.add_argument("--only", nargs="+", default=["soup_can", "bean_can", "pickle_jar", "sauce_bottle"])
    args = p.parse_args()
    base = {k: v for k, v in os.environ.items() if k not in WORKER_THREAD_VARIABLES}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        batch(tmp / "warm", args.only[:1], args.angles[:1], args.workers, base)  # loads, caches
        cores = str(os.cpu_count())
        t_many, many = batch(tmp / "many", args.only, args.angles, args.workers,
                             {**base, **{v: cores for v in WORKER_THREAD_VARIABLES}})
        t_one, one = batch(tmp / "one", args.only, args.angles, args.workers, base)
    same = many.keys() == one.keys() and all(all(many[k][x] == one[k][x] for x in KEYS) for k in many)
    print(f"{len(one)} NN-ESC runs, {args.workers} workers, {os.cpu_count()} cores:")
    print(f"  libraries' own thread pools ({cores} threads each): {t_many:6.1f} s wall")
    print(f"  single-threaded workers (the runner's default):  {t_one:6.1f} s wall   ratio {t_many / t_one:.2f}x")
    print(f"  same success, time to 95%, final guess and probability run for run: {same}")


if __name__ == "__main__":
    main()
