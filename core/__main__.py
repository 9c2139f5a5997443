"""``python -m core``: the Kasumi command line."""

import sys

from .cli.main import main

sys.exit(main())
