"""Peak memory of a recognition batch run in one process (``--workers 1``), with each run's
diagram released (``av_drake.diagram_io.release_diagram``, what ``run_recognition`` does) and
without (the pydrake 1.51 default: a diagram holding a LeafSystem written in Python is never
freed), side by side, and whether the runs agree.

    .venv/bin/python benchmarks/batch_memory.py [--angles 0 60 120] [--only soup_can bean_can ...]

The recognizer of the built-in set is trained first if it is not cached (not measured).
"""

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

KEYS = ("success", "time_to_95", "final_guess", "final_p_best", "steps_past_bound", "sim_time")
#: The batch command, with the release switched off when the first argument is "keep".
#: The child writes its own peak resident memory (KiB) into the file of the second argument.
CHILD = """
import resource, sys
if sys.argv[1] == "keep":
    import av_drake.recognition.run as run
    run.release_diagram = lambda diagram: None
from av_drake.cli import main
code = main(sys.argv[3:])
open(sys.argv[2], "w").write(str(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss))
sys.exit(code)
"""


def batch(out, only, angles, mode):
    """Run the batch in a child process; (wall s, peak RSS MiB of the child, lines by run id)."""
    peak_file = Path(str(out) + ".peak")
    cmd = [sys.executable, "-c", CHILD, mode, str(peak_file), "experiments", "recognition", "--out", str(out),
           "--methods", "nn_esc", "--angles", *map(str, angles), "--only", *only,
           "--conditions", "no-occlusion", "occlusion", "--workers", "1", "--no-progress"]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    lines = {r["run_id"]: r for r in map(json.loads, (out / "results.jsonl").open())}
    return wall, int(peak_file.read_text()) / 1024.0, lines


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--angles", type=float, nargs="+", default=[0, 60, 120])
    p.add_argument("--only", nargs="+", default=["soup_can", "bean_can"])
    args = p.parse_args()
    # Train (or find) the recognizer first, outside the measured batches.
    subprocess.run([sys.executable, "-m", "av_drake.cli", "experiments", "recognition", "--out",
                    tempfile.mkdtemp(), "--methods", "passive", "--angles", "0", "--only", args.only[0],
                    "--conditions", "no-occlusion", "--no-progress"], check=True, stdout=subprocess.DEVNULL)
    with tempfile.TemporaryDirectory() as tmp:
        one = batch(Path(tmp) / "one", args.only[:1], args.angles[:1], "release")
        released = batch(Path(tmp) / "release", args.only, args.angles, "release")
        kept = batch(Path(tmp) / "keep", args.only, args.angles, "keep")
    n, n1 = len(released[2]), len(one[2])
    print(f"{n} recognition runs in one process (--workers 1):")
    print(f"  diagrams released (run_recognition): peak {released[1]:7.0f} MiB, {released[0]:6.1f} s")
    print(f"  diagrams kept (pydrake's default):   peak {kept[1]:7.0f} MiB, {kept[0]:6.1f} s")
    print(f"  peak memory kept / released: {kept[1] / released[1]:.2f}; "
          f"difference per run {(kept[1] - released[1]) / n:.0f} MiB")
    print(f"  released, growth per run beyond the first {n1}: {(released[1] - one[1]) / (n - n1):.1f} MiB "
          f"(peak {one[1]:.0f} MiB after {n1})")
    same = all({k: a.get(k) for k in KEYS} == {k: kept[2][rid].get(k) for k in KEYS}
               for rid, a in released[2].items())
    print(f"  runs identical ({', '.join(KEYS)}): {same}")


if __name__ == "__main__":
    main()
