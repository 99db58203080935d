"""The argument checks of ``bench control``: seed ranges, subsets of names, the
curve's numbers of demonstrations.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from khepera.errors import ConfigError

if TYPE_CHECKING:
    pass


def seed_range(text: str) -> range:
    """``A-B`` (inclusive) or a single seed."""
    import argparse

    parts = text.split("-")
    try:
        if len(parts) == 1:
            a = b = int(parts[0])
        elif len(parts) == 2:
            a, b = int(parts[0]), int(parts[1])
        else:
            raise ValueError
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a seed range like 100-109") from None
    if a < 0 or b < a:
        raise argparse.ArgumentTypeError(f"{text!r}: a range A-B needs 0 <= A <= B")
    return range(a, b + 1)


def _subset(text: str, known: tuple[str, ...], what: str) -> tuple[str, ...]:
    chosen = tuple(s.strip() for s in text.split(",") if s.strip())
    for name in chosen:
        if name not in known:
            raise ConfigError(f"--{what}: unknown {name!r}; choose from {', '.join(known)}.")
    return chosen


# --- training --------------------------------------------------------------------


def parse_curve(text: str) -> list[int | None]:
    """``1,2,4,all``: amounts of demonstrations per skill (None: all)."""
    amounts: list[int | None] = []
    for part in (p.strip() for p in text.split(",") if p.strip()):
        if part == "all":
            amounts.append(None)
            continue
        try:
            amount = int(part)
        except ValueError:
            amount = 0
        if amount < 1:
            raise ConfigError(f"--curve: {part!r} is not a number of demonstrations >= 1 or 'all'.")
        amounts.append(amount)
    if not amounts:
        raise ConfigError("--curve needs at least one amount, e.g. 1,2,4,all.")
    return amounts
