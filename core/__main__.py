"""``python -m terrain_skeleton.core``: the command line."""
import sys

from .cli.skeleton import main

sys.exit(main())
