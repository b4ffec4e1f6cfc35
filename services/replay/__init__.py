"""Replaying recordings: regression checks of a service, and playback onto the bus."""
