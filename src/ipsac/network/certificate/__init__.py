"""The network's certificate: a rigorous upper bound on the optimum's rate of (J-12).

:func:`ipsac.network.certificate.certify.certify` computes it; the proof is in
``docs/theory/network-certificate.md``.
"""
