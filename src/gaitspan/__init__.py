"""GaitSpan: grow a frozen walking seed into jogging and running."""

__version__ = "0.1.0"
