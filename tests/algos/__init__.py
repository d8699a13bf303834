"""Tests of gaitspan.algos."""
