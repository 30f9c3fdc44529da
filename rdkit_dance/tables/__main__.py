"""``python -m rdkit_dance.tables ARGS`` is ``rdkit-dance tables ARGS``."""
import sys

from ..cli import main

sys.exit(main(["tables"] + sys.argv[1:]))
