"""Tests of gaitspan.train."""
