"""``python -m sgo_drake.cli``: the ``sgo-drake`` command line."""

import sys

from sgo_drake.cli import main

if __name__ == "__main__":
    sys.exit(main())
