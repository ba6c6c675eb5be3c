"""The benchmark subcommands print their figures as JSON."""

import json
import subprocess
import sys


def test_perf_socp_prints_json():
    proc = subprocess.run(
        [sys.executable, "-m", "app.cli", "perf", "socp", "--n", "300", "--json"],
        capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    for key in ("socp_reused_p50_ms", "socp_fresh_p99_ms", "pyramid_p50_ms",
                "tick_robust_p50_ms", "tick_robust_p99_ms", "tick_tacdexgrasp_p50_ms"):
        assert data[key] > 0
