"""The journal's figures and their claims."""
