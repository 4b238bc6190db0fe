"""Recorded systems: real-hand recordings read safely and mapped into the episode store."""
