"""`python -m bench ...`: the `bench` command (for a venv without the console script on PATH)."""

import sys

from bench.cli import main

sys.exit(main())
