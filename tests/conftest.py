import os
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
# the measurements of benchmarks/ (not installed) are importable from the source tree
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("MPLBACKEND", "Agg")


def flat_settings(**kw):
    """SOLSettings from the flat names of 0.6 (``threshold=...``), mapped as ``--set`` maps them."""
    from solcasadi import SOLSettings
    return SOLSettings().with_(**kw)
