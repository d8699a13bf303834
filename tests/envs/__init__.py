"""Tests of gaitspan.envs."""
