"""Put ``plugins/`` on sys.path only while ``intermash_dit`` is not yet an installed package."""

import importlib.util
import sys
from pathlib import Path

if importlib.util.find_spec("intermash_dit") is None:
    sys.path.append(str(Path(__file__).resolve().parents[2] / "plugins"))
