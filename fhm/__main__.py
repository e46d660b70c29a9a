"""``python -m fhm`` is the ``fhm`` command."""

import sys

from .cli import main

sys.exit(main())
