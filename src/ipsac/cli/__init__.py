"""The command line: a thin layer over the public API (``ipsac``, ``ipsac network``)."""
