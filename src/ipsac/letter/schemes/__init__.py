"""The letter's schemes beyond the closed forms: the certified optimum."""
