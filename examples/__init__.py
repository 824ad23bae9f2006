"""User-side examples of planquad's public API (controllers, a notebook)."""
