"""``python -m tisearch``: the command-line interface."""

import sys

from tisearch.cli import main

if __name__ == "__main__":
    sys.exit(main())
