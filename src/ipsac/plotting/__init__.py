"""Plotting shared by both models: the style, sweep plots."""
