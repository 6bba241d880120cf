"""Tests of ipsac.network (a package so that its test module names do not clash with the letter's)."""
