"""Compile the cell's numba kernels into their cache (``__pycache__`` beside their modules), so
that no process of the cell compiles them as it starts: ``make install`` and the image's build
run it (``python -m compliant_cell.services.warm``; a second run only loads them)."""

from __future__ import annotations

import time


def main() -> None:
    t0 = time.monotonic()
    # lazy: timed, since importing the kernels' modules compiles or loads them
    from ..control.presets import CONFIGS, arm_params
    from ..protocol.messages import ARMS
    from ..sim_cell.config import SimConfig
    from .direct import DirectCell

    cell = DirectCell(SimConfig())  # every kernel runs in a tick of the sweep path
    cell.run({arm: arm_params(CONFIGS["E"], arm) for arm in ARMS}, 8.0, ticks=3,
             until_outcome=False)
    print(f"numba kernels compiled or loaded from their cache in {time.monotonic() - t0:.1f} s")


if __name__ == "__main__":
    main()
