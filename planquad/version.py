"""The package version, importable from every layer without importing the public API."""

__version__ = "0.2.0"

# Every version that has shipped: a log naming any other writer misstates where it came from,
# and replay --verify refuses it rather than excuse its differences as another version's numerics.
RELEASES = ("0.1.0", __version__)
