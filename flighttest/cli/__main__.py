"""`python -m flighttest.cli`: the `flighttest` console script."""
import sys

from flighttest.cli import console

sys.exit(console())
