"""The command line's progress display: a tqdm bar per stage."""

from __future__ import annotations

import time


class Progress:
    """A tqdm bar per stage: episodes of the collection (transitions/s in its postfix), then each stage's cells."""

    def __init__(self, enabled: bool):
        self.bar = None
        self.enabled = enabled
        self.stage: str | None = None
        self.start = time.perf_counter()
        self.first: int | None = None

    def __call__(self, done: int, total: int, transitions: int, stage: str = "collect") -> None:
        if not self.enabled:
            return
        from tqdm import tqdm

        if self.bar is None or stage != self.stage:
            self.close()
            unit = "ep" if stage == "collect" else "cell"
            self.bar = tqdm(total=total, initial=done, unit=unit, desc=stage, dynamic_ncols=True)
            self.stage, self.first, self.start = stage, transitions, time.perf_counter()
            return
        self.bar.update(done - self.bar.n)
        if stage == "collect":
            rate = (transitions - (self.first or 0)) / max(1e-9, time.perf_counter() - self.start)
            self.bar.set_postfix(transitions=transitions, per_s=f"{rate:.0f}")

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
