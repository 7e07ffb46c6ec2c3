"""The GPU check: everything a CUDA machine must show before experiments run on it, in one command.

On a machine with CUDA it runs, in order, and prints each step's output and wall time:

1. the device-sensitive tests on the GPU (``pytest -m device_sensitive --device cuda``);
2. the main job on the GPU (``sb3-stitch train --device cuda``: GCDQN-TD on Quarters 4x4), whose
   train / test success it prints;
3. ``bench/train_throughput.py --device cuda`` for the small and the big critic, fp32 and bf16;
4. a slice of a paper-scale run (GCDQN-TD on Few-to-Many 5x5, the full-scale config: 1024 envs), stopped
   after ``--slice-seconds`` by SIGINT (the CLI checkpoints and exits), with its env steps/s and updates/s
   read from the run's ``progress.csv``.

On a machine without CUDA it says so and exits 0, so that it can sit in any checklist.

    python bench/gpu_check.py [--slice-seconds 180]      (or: make gpu-check)
"""

from __future__ import annotations

import argparse
import csv
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parent.parent


def run(title: str, command: list[str], timeout: float | None = None) -> int:
    """Run ``command`` from the repository root, streaming its output; its exit status."""
    print(f"\n=== {title}\n$ {' '.join(command)}", flush=True)
    start = time.perf_counter()
    process = subprocess.Popen(command, cwd=ROOT)
    try:
        status = process.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        process.send_signal(signal.SIGINT)  # the CLI checkpoints and exits at the next safe point
        status = process.wait()
    print(f"=== {title}: exit {status} after {time.perf_counter() - start:.0f} s", flush=True)
    return status


def slice_rates(run_dir: Path) -> str:
    """Env steps/s and updates/s of a stopped run, from the last row of its ``progress.csv``."""
    progress = sorted(run_dir.rglob("progress.csv"))
    if not progress:
        return "no progress.csv written (the slice ended before the first log)"
    with progress[0].open() as handle:
        rows = [row for row in csv.DictReader(handle) if row.get("time/time_elapsed")]
    if not rows:
        return "progress.csv has no timed row yet"
    last = rows[-1]
    elapsed = float(last["time/time_elapsed"])
    steps = float(last.get("time/total_timesteps") or 0)
    updates = float(last.get("train/n_updates") or 0)
    return (f"{steps:,.0f} env steps and {updates:,.0f} updates in {elapsed:.0f} s: "
            f"{steps / elapsed:,.0f} env steps/s, {updates / elapsed:,.1f} updates/s (fps column: "
            f"{last.get('time/fps', '?')})")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--slice-seconds", type=float, default=180.0,
                        help="wall time of the paper-scale slice before it is stopped")
    args = parser.parse_args()
    if not torch.cuda.is_available():
        print("gpu_check: no CUDA device on this machine (torch.cuda.is_available() is False); "
              "nothing to check.")
        return 0
    print(f"gpu_check: {torch.cuda.get_device_name(0)}, torch {torch.__version__}, "
          f"CUDA {torch.version.cuda}, native bf16: "
          f"{torch.cuda.is_bf16_supported(including_emulation=False)}", flush=True)
    python = sys.executable
    statuses = {}
    with tempfile.TemporaryDirectory(prefix="gpu_check_") as scratch:
        scratch_dir = Path(scratch)
        statuses["tests"] = run("device-sensitive tests on cuda", [
            python, "-m", "pytest", "-q", "-p", "no:xdist", "-m", "device_sensitive", "--device", "cuda"])
        statuses["main job"] = run("main job on cuda", [
            python, "-m", "sb3_stitch.cli", "train", "--device", "cuda", "--no-progress-bar",
            "--run-dir", str(scratch_dir / "main")])
        statuses["throughput"] = run("train_throughput on cuda (small and big critics, fp32 and bf16)", [
            python, "bench/train_throughput.py", "--device", "cuda", "--rollouts", "3", "--only",
            "GCDQN-TD (ensemble 2", "GCDQN-TD (big critic", "crl (big critic", "crl"])
        slice_dir = scratch_dir / "paper_scale"
        run(f"{args.slice_seconds:.0f} s of a paper-scale run (GCDQN-TD, Few-to-Many 5x5, 1024 envs)", [
            python, "-m", "sb3_stitch.cli", "train", "--device", "cuda", "--scale", "full", "--algo", "gcdqn",
            "--task", "few_to_many", "--grid-size", "5", "--n-boxes", "3", "--n-on-target", "1",
            "--no-progress-bar", "--eval-freq", "100000000", "--run-dir", str(slice_dir)],
            timeout=args.slice_seconds)
        print(f"\npaper-scale slice: {slice_rates(slice_dir)}")
    failed = [name for name, status in statuses.items() if status != 0]
    print(f"\ngpu_check: {'failed: ' + ', '.join(failed) if failed else 'every step passed'}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
