"""Developer tools for build.py and the tests (standard library only)."""
