"""Tests of gaitspan.cli."""
