"""Memory O(beads + contacts): the reference's full scene fits in 2 GB (slow)."""

import subprocess
import sys

import pytest

CODE = """
import resource
import granflow as gf
s = gf.Scene.drum(drum_diameter=0.45)
e = gf.dem.Engine(s, dt=1.23e-6)
e.step(20)
e._rebuild()
print(s.n_beads, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
"""


@pytest.mark.slow
def test_reference_scene_within_2_gb():
    out = subprocess.run([sys.executable, "-c", CODE], capture_output=True, text=True, check=True)
    n, mb = out.stdout.split()
    assert 65_000 < int(n) < 66_500  # the reference's 65 863 beads (fill 0.4 -> 65 88x)
    assert float(mb) < 2048
