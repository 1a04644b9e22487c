"""Where etcgen reads its shipped files and writes what it builds.

The templates, the hand-written firmware, the MCU profiles and the default throttle are package
data (``etcgen.templates``, ``etcgen.firmware``, ``etcgen.data``), found through the installed
package and never through a path relative to a checkout. What etcgen builds (the controller
cache, host libraries for the SIL bench, cross builds) goes under ``build/`` in the working
directory, or under ``$ETCGEN_BUILD`` when that is set.
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path


def package_dir(name: str) -> Path:
    """The directory of the data package ``etcgen.<name>`` (templates, firmware, data)."""
    return Path(str(resources.files(f"etcgen.{name}")))


def firmware_dir() -> Path:
    """The hand-written C shipped with etcgen: ``pid/`` (PID baseline), ``pil/`` (QEMU image)."""
    return package_dir("firmware")


def build_dir() -> Path:
    """The root of etcgen's build products: ``$ETCGEN_BUILD`` or ``./build``."""
    return Path(os.environ.get("ETCGEN_BUILD", "build"))
