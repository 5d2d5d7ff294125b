"""`granmix ratio --closure`: a2 per species in the text and JSON outputs."""

import json
import subprocess
import sys

import numpy as np

from granmix import FreeCooling, Mixture
from granmix.theory import steady_state


def run(*args):
    return subprocess.run([sys.executable, "-m", "granmix", *args], capture_output=True, text=True)


def test_ratio_closure_sonine_json_and_text():
    args = ("ratio", "--mass", "1", "8", "--diameter", "1", "2", "--alpha", "0.8",
            "--heating", "free-cooling", "--closure", "sonine")
    out = run(*args, "--json")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    expect = steady_state(Mixture.binary(8.0, 2.0, 1.0, 0.8), FreeCooling(), closure="sonine")
    assert data["closure"] == "sonine" and len(data["a2"]) == 2
    assert np.allclose(data["a2"], expect.a2, rtol=1e-12)
    assert data["temperature_ratio"] == expect.temperature_ratio
    text = run(*args)
    assert text.returncode == 0 and "a2_i" in text.stdout
    assert f"{expect.a2[0]:.6g}" in text.stdout
    bad = run("ratio", "--mass", "1", "2", "--closure", "sonnine")
    assert bad.returncode == 2 and "closure" in bad.stderr and "Traceback" not in bad.stderr
