"""The installed version of ipsac, ``__version__`` (its package metadata).

A module of its own, below every other one, so that modules which record the version
(:mod:`ipsac.sweep`) need not import the package ``ipsac``, which imports them.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("ipsac")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0+unknown"
