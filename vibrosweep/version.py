"""The installed package's version (the project's metadata), or a marker for a source tree."""
from importlib.metadata import PackageNotFoundError, version as _version

try:
    __version__ = _version("vibrosweep")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"
