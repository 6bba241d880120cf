"""Tests of ipsac.core."""
