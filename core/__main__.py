"""``python -m core``: the Kasumi command line (:func:`core.cli.main.console`, as the ``kasumi`` script)."""

import sys

from .cli.main import console

sys.exit(console())
