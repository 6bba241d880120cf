"""Shared pieces of both models: errors, parameter sets, Prop. 1's beamforming, progress, files."""
