"""The letter's certificate: a rigorous upper bound on the optimum's throughput."""
