"""Recordings: the MCAP reader and writer every tool shares, and exports to other viewers."""
