"""Entry point of installs made before the application moved to :mod:`sb3_trustcomm.experiment` (their ``trustcomm``
script imports ``sb3_trustcomm.cli:main``). ``setup.cfg`` points at ``sb3_trustcomm.experiment.cli:main``; delete this
package once no such install is left (a ``pip install -e .`` rewrites the script)."""

from sb3_trustcomm.experiment.cli import main

__all__ = ["main"]
