"""Tests of the reference stroke library."""
