"""The README's design-script example runs and prints what its comment says."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path


def test_readme_example_runs() -> None:
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    code = re.search(r"```python\n(.*?)```", text, re.S)
    assert code is not None
    out = subprocess.run([sys.executable, "-c", code.group(1)], capture_output=True, text=True, check=True).stdout
    first = out.splitlines()[0].split()
    assert first[0] == "optimal"
    assert abs(float(first[1]) - 0.22154) < 1e-5 and abs(float(first[2]) - float(first[1])) < 1e-6
    assert "NOT stationary" in out and "verdict                       | not stationary" in out


def test_readme_continuous_time_script_runs() -> None:
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    script = next(b for b in blocks if "from_continuous_statespace" in b)
    assert len(script.strip().splitlines()) <= 10
    out = subprocess.run([sys.executable, "-W", "error", "-c", script], capture_output=True, text=True,
                         check=True).stdout.splitlines()
    status, beats_lqr, rate = out[0].split()
    assert status == "optimal" and beats_lqr == "True" and float(rate) > 0
    assert out[1] == "True True"


def test_readme_rule_verdict_script_runs() -> None:
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    script = next(b for b in blocks if "stationary_points" in b)
    out = subprocess.run([sys.executable, "-W", "error", "-c", script], capture_output=True, text=True,
                         check=True).stdout.splitlines()
    assert out[0] == "attracting 0 0.954619"
    assert any(line.startswith("saddle 2 ") for line in out[1:-1])
    assert out[-1] == "not stationary attracting True"
