"""A pointer, not code: the two-arm cell's run-folder plots moved into `coiler.plots` (one set for every cell).

``python -m coiler.plots_dual RUN_DIR OUT.png`` (the old way to draw the README picture) prints the new command on one
line and exits 2.
"""

import sys

if __name__ == "__main__":
    print("coiler.plots_dual moved: python -m coiler.plots RUN_DIR OUT.png", file=sys.stderr)
    sys.exit(2)
