"""Regenerate the letter benchmark suite and its leaderboard (one command).

    python bench/letter/make_suite.py [--workers 2] [--only NAME,...]

See ``bench/suite_tools.py``: every built-in scheme on every scenario of
:func:`ipsac.letter.suite.suite_recipe`; writes ``src/ipsac/letter/data/suite-1.json`` and
``bench/results/letter_suite.{csv,md,json}``.
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from suite_tools import main  # noqa: E402  (bench/ is not a package)

if __name__ == "__main__":
    raise SystemExit(main("letter"))
