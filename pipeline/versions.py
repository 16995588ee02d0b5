"""Versions of railvib and of the packages its results depend on (for manifests and reports)."""

from __future__ import annotations

import platform
from functools import cache

#: distributions whose versions a report lists (results depend on them)
PACKAGES = (
    "railvib",
    "numpy",
    "scipy",
    "pyarrow",
    "msgspec",
    "matplotlib",
    "jinja2",
    "rerun-sdk",
    "mcap",
)


@cache
def version_of(dist: str, missing: str = "not installed") -> str:
    """The installed version of distribution ``dist``, else ``missing``."""
    # importlib.metadata (about 0.05 s) only when a version is asked for, not by `railvib --help`
    from importlib.metadata import PackageNotFoundError, version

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
