"""Pipeline speed: the smoke study end to end and the generate throughput per preset lattice.

Measures, in fresh temporary workspaces, with the default local executor:
  * `wingopt run all --preset smoke` wall time (target: under 120 s on 2 cores) and
    that a second `run all` does nothing;
  * generate throughput (cases/s) on each preset's lattice from a sample of cases,
    and the time it implies for that preset's full case count.
Writes bench/results/pipeline.json.

    python bench/pipeline_bench.py [--sample 500]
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
from pathlib import Path

from wingopt.pipeline import load_preset

ROOT = Path(__file__).resolve().parents[1]


def wingopt(*args: str) -> tuple[float, str]:
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, "-m", "wingopt", *args], capture_output=True, text=True, check=True)
    return time.perf_counter() - t0, res.stdout


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sample", type=int, default=500, help="cases per lattice throughput sample")
    args = ap.parse_args()
    out: dict = {"machine": {"cpus": os.cpu_count(), "python": platform.python_version()}}
    with tempfile.TemporaryDirectory() as tmp:
        ws = Path(tmp) / "smoke"
        seconds, _ = wingopt("run", "all", "--workspace", str(ws), "--preset", "smoke")
        again, text = wingopt("run", "all", "--workspace", str(ws))
        out["smoke_run_all_s"] = round(seconds, 1)
        out["smoke_second_run_up_to_date"] = "everything is up to date" in text
        print(f"smoke run all: {seconds:.1f} s (target < 120 s); second run {again:.1f} s, "
              f"up to date: {out['smoke_second_run_up_to_date']}")
        for preset in ("smoke", "quick", "paper"):
            p = load_preset(preset)
            ws = Path(tmp) / f"gen-{preset}"
            n = max(300, args.sample)
            wingopt("run", "generate", "--workspace", str(ws), "--preset", preset, "--set", f"study.n_cases={n}")
            m = json.loads((ws / "artifacts/generate/metrics.json").read_text())["timing"]
            rate = m["cases_per_second"]
            full = p.study.n_cases / rate
            out[preset] = {"lattice": f"{p.solver.n_chord}x{p.solver.n_span}", "sample_cases": n,
                           "cases_per_second": rate, "full_generate_s": round(full, 1), "n_cases": p.study.n_cases}
            print(f"{preset:6s} lattice {p.solver.n_chord}x{p.solver.n_span}: {rate:.1f} cases/s "
                  f"-> {p.study.n_cases} cases in {full / 60:.1f} min")
    path = ROOT / "bench" / "results" / "pipeline.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
