"""Tests of ipsac.engine."""
