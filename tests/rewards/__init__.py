"""Tests of gaitspan.rewards."""
