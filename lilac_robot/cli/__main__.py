# Exercised by tests/test_cli.py
"""`python -m lilac_robot.cli` runs the `lilac` command."""

import sys

from lilac_robot.cli import main

sys.exit(main())
