"""The letter's model (Meng et al., IEEE WCL 2022): one user, one target, a line."""
