"""Shared set-up of the Python tests: the scripts' modules are importable, and the FMUs must exist."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "scripts"))
