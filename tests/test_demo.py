"""The README's demo command runs end to end on this machine and cleans up after itself."""
import os
import subprocess
import sys


def test_demo_runs_and_stops_everything():
    out = subprocess.run([sys.executable, "-m", "lfd_demo.demo"], capture_output=True, text=True,
                         timeout=300, env=os.environ)
    assert out.returncode == 0, out.stdout + out.stderr
    rows = [l for l in out.stdout.splitlines() if l.startswith("| gp8 ") or l.startswith("| irb1600 ")]
    assert len(rows) == 2, out.stdout
    for row in rows:
        assert float(row.split("|")[3]) < 1e-6, row     # IK gave the configuration back
    assert "stopped every process it started" in out.stdout
