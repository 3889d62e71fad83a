"""Headless pictures of the shear cell and its profiles (no display needed: matplotlib's Agg)."""
