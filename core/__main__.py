"""``python -m terrain_skeleton.core``: the command line."""
import sys

from .cli import main

sys.exit(main())
