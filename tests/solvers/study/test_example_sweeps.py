"""examples/sweeps: the Eq. 29 study spec parses, and the figure script draws from a (small) store of it."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import solvers
from solvers.study.spec import load_spec, loads_spec

ROOT = Path(__file__).resolve().parents[3]
SWEEPS = ROOT / "examples" / "sweeps"


def test_eq29_study_figure_from_its_parquet_store(tmp_path: Path) -> None:
    spec = load_spec(SWEEPS / "eq29_vs_optimum.toml")
    assert spec.swept == ("spectral_radius", "seed") and len(spec.tasks) == 20
    text = (SWEEPS / "eq29_vs_optimum.toml").read_text().replace("seeds = 10", "seeds = [4, 7]")
    small = loads_spec(text.replace("max_steps = 30000", "max_steps = 3000"), SWEEPS / "small.toml")
    res = solvers.sweep(small.tasks, scheduler="synchronous", progress=False, out=tmp_path)
    assert len(res) == 4 and res.stats.failed == 0
    assert all(r.optimum_certified and r.optimum_value > r.rule_value for r in res)  # Eq. 29 stops below the optimum
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, str(SWEEPS / "plot_eq29_study.py"), str(tmp_path)], capture_output=True,
                         text=True, env=env, timeout=120, check=True).stdout
    assert "4 worlds" in out
    assert (tmp_path / "eq29_study.png").read_bytes().startswith(b"\x89PNG")
