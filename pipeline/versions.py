"""Versions of railvib and of the packages its results depend on (for manifests and reports)."""

from __future__ import annotations

import platform
from importlib.metadata import PackageNotFoundError, version

#: distributions whose versions a report lists (results depend on them)
PACKAGES = (
    "railvib",
    "numpy",
    "scipy",
    "pyarrow",
    "pydantic",
    "matplotlib",
    "jinja2",
    "rerun-sdk",
    "mcap",
)


def version_of(dist: str, missing: str = "not installed") -> str:
    """The installed version of distribution ``dist``, else ``missing``."""
    try:
        return version(dist)
    except PackageNotFoundError:
        return missing


def railvib_version() -> str:
    """railvib's own version; ``unknown`` when running from a source tree that is not installed."""
    return version_of("railvib", missing="unknown")


def package_versions() -> dict[str, str]:
    """Python's version and those of :data:`PACKAGES`."""
    return {"python": platform.python_version(), **{p: version_of(p) for p in PACKAGES}}
