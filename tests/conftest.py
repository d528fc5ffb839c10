"""Set-up shared by the whole suite: figures are drawn off screen, whatever the machine."""

import os

# before any test module imports matplotlib: its backend is chosen at first import
os.environ.setdefault("MPLBACKEND", "Agg")
