"""Tests of gaitspan.eval."""
