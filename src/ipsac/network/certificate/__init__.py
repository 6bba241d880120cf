"""The network's certificate: a rigorous upper bound on the optimum's rate."""
