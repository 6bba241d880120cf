"""``python -m ipsac``: the command line (:func:`ipsac.cli.main.main`)."""

import sys

from ipsac.cli.main import main

if __name__ == "__main__":  # pragma: no cover - exercised by a subprocess test
    sys.exit(main())
