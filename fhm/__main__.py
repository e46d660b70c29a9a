"""``python -m fhm`` is the ``fhm`` command."""

import sys

try:
    from .cli import main
except KeyboardInterrupt:  # Ctrl-C while the CLI's modules import: main() handles it from then on
    sys.stderr.write("interrupted\n")
    sys.exit(130)

sys.exit(main())
