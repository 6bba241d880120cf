"""Schemes of the network model: each ``fn(scenario, **options) -> NetworkSolution``.

Registered by name in :data:`ipsac.network.dispatch.SCHEMES`.
"""
