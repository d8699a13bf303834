"""Tests of gaitspan.robots."""
