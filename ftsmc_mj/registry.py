"""The controller registry: name → class, gains dataclass, description.

Every front end (config, CLI, sweeps, batches, ``compare``, ``reproduce``, the viewer's
dropdown) reads the controllers from here. (Stub of the open-testbed issue: today it lists the
two built-ins; ``names()`` and ``describe()`` keep their signatures when it grows.)
"""

from __future__ import annotations


def names() -> tuple[str, ...]:
    """Registered controller names, built-ins first."""
    from .controller import CONTROLLERS
    return tuple(CONTROLLERS)


def describe(name: str) -> str:
    """One line about controller ``name``."""
    return {"ftsmc": "the paper's TSM-DO + finite-time TSM controller (eq. 9-24)",
            "dobsmc": "DOB-SMC baseline standing in for the paper's ref. [48]"}.get(name, name)
