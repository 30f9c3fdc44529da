"""``python -m rdkit_dance.cli``: the same as the ``rdkit-dance`` command."""
from . import run

run()
