"""The example scripts run and print what they promise."""

import subprocess
import sys
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def test_theory_quickstart_runs():
    out = subprocess.run([sys.executable, str(EXAMPLES / "theory_quickstart.py")],
                         capture_output=True, text=True, check=True)
    assert "white-noise: T1/T2 = 0.7007" in out.stdout
    assert "free-cooling: T1/T2 = 0.8232" in out.stdout
