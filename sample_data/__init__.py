"""Bundled sample data (a small subset of the ORL faces, see README.md here)."""
