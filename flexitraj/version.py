"""The version of flexitraj."""
__version__ = "0.1.0"
