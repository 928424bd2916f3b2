"""Start-up benchmark: ``pictl --help`` and ``import pictl`` against ``python -c pass``.

Each command runs in a fresh interpreter (the same one that runs this script), interleaved with
the baseline ``python -c pass`` so that a busy machine slows both alike; the minimum over the
repeats is reported, the least disturbed run. Targets: ``pictl --help`` under 0.5 s (issue 19;
meant for an idle machine, so a miss is reported beside the baseline, which tells how busy the
machine was), and ``import pictl`` loads no ``scipy.stats`` (checked, not timed).

Exits with status 1 if ``scipy.stats`` is imported or ``pictl --help`` fails. Run directly or
through ``bench/run.py``.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
REPEATS = 7
HELP_TARGET_S = 0.5
COMMANDS = {
    "python -c pass": [sys.executable, "-c", "pass"],
    "import numpy": [sys.executable, "-c", "import numpy"],
    "import pictl": [sys.executable, "-c", "import pictl"],
    "import solvers": [sys.executable, "-c", "import solvers"],
    "pictl --help": [sys.executable, "-m", "solvers.app.cli", "--help"],
}


def run_once(cmd: list[str]) -> float:
    """Wall-clock seconds of one run of ``cmd`` (its output discarded)."""
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main() -> int:
    best = dict.fromkeys(COMMANDS, float("inf"))
    for _ in range(REPEATS):
        for name, cmd in COMMANDS.items():
            best[name] = min(best[name], run_once(cmd))
    base = best["python -c pass"]
    for name, t in best.items():
        print(f"{name:<16} {t:6.3f} s  ({t / base:5.1f}x python -c pass)")
    code = "import sys, pictl; print('scipy.stats' in sys.modules)"
    stats = subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True, capture_output=True, text=True)
    loaded = stats.stdout.strip() == "True"
    print(f"import pictl loads scipy.stats: {loaded}")
    help_t = best["pictl --help"]
    verdict = "met" if help_t < HELP_TARGET_S else "missed (idle-machine target; see the baseline)"
    above = help_t - base
    print(f"pictl --help {help_t:.3f} s, {above:.3f} s above bare python: target < {HELP_TARGET_S} s {verdict}")
    return 1 if loaded else 0


if __name__ == "__main__":
    raise SystemExit(main())
