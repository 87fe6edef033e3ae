"""``python -m rsjax.tabular acc --out DIR``: see ``rsjax.tabular.cli``."""
import sys

from .cli import main

sys.exit(main())
