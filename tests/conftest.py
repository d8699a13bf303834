"""Test-wide settings: no test may touch the network, so assets are never fetched on first use."""

import os
import sys
from pathlib import Path

os.environ.setdefault("GAITSPAN_AUTO_DOWNLOAD", "0")
sys.path.insert(0, str(Path(__file__).parent))  # tests import their helpers (toy_envs) by module name
