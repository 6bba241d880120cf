"""Tests of ipsac.letter."""
