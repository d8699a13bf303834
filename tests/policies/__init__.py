"""Tests of gaitspan.policies."""
