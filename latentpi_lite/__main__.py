"""Entry point: ``python -m latentpi_lite reproduce --help``."""

import sys

from latentpi_lite.pipeline.reproduce import main

if __name__ == "__main__":
    sys.exit(main())
