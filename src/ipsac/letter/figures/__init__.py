"""The letter's figures and their claims."""
