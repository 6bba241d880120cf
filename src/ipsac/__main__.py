"""``python -m ipsac``: the command line (:func:`ipsac.cli.main`)."""

import sys

from .cli import main

if __name__ == "__main__":  # pragma: no cover - exercised by a subprocess test
    sys.exit(main())
