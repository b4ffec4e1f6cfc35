"""mapper package."""
