"""Tests of gaitspan.sim."""
