"""sb3-trustcomm: TrustCommNet as a Stable-Baselines3 extension."""

import os

with open(os.path.join(os.path.dirname(__file__), "version.txt")) as _f:
    __version__ = _f.read().strip()
