"""``python -m sb3_trustcomm`` = the ``trustcomm`` command line."""

import sys

from sb3_trustcomm.experiment.cli import main

if __name__ == "__main__":
    sys.exit(main())
