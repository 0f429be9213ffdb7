"""Renders, plots and viewers. Nothing in the library imports ``viz``."""
