"""Analyses that reproduce the paper's figures (computation, plotting and report writing kept apart)."""
