#!/usr/bin/env python3
"""Start the PNMPC node suite (the same code as `pnmpc start`). See `--help`."""

import sys

from pnmpc_ros.start import main

if __name__ == "__main__":
    sys.exit(main())
