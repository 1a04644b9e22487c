"""Progress display of the synthesis: one bar per stage and level (tqdm), or nothing."""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

from tqdm import tqdm


class Progress:
    """Progress bars on stderr: ``stage`` opens a bar and returns its tick function."""

    def __init__(self, enabled: bool = True) -> None:
        self.enabled = enabled
        self._bar: Any = None

    def stage(self, name: str, total: int, z: int | None = None) -> Callable[[int], None]:
        """Open the bar of a stage (``z``: the level, if any) and return ``tick(n)``."""
        self.close()
        desc = name if z is None else f"level {z}: {name}"
        self._bar = tqdm(
            total=total,
            desc=desc,
            unit="task",
            file=sys.stderr,
            disable=not self.enabled,
            leave=False,
            dynamic_ncols=True,
        )
        return self._bar.update

    def level_done(self, z: int, stats: dict[str, float]) -> None:
        """Print one summary line of a finished level."""
        self.close()
        if self.enabled:
            tqdm.write(
                f"level {z}: {int(stats['kept'])} regions of {int(stats['candidates'])} "
                f"candidates, {stats['seconds']:.1f} s, sampled loss {stats['capped_loss']:.4f}, "
                f"{stats.get('flash_bytes', 0):.0f} of its {stats.get('flash_share', 0):.0f} "
                f"bytes of flash" + (" (full)" if stats.get("flash_full") else ""),
                file=sys.stderr,
            )

    def note(self, text: str) -> None:
        self.close()
        if self.enabled:
            tqdm.write(text, file=sys.stderr)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
