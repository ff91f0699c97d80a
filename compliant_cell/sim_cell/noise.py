"""The seeded sensing noise of an episode's published states."""

from __future__ import annotations

import numpy as np

from ..protocol.messages import ARMS

__all__ = ["SENSING_NOISE", "SensingNoise"]


#: The sensing noise a sweep's repetitions differ by (rad, N): about a Panda's joint encoder
#: resolution and an ATI Mini45's F/T noise. Not measured here.
SENSING_NOISE = (2e-5, 0.05)
#: The F/T noise per component, per newton of ``ft_noise_n``: torques a hundredth (N m).
_FT_NOISE_SCALE = np.array([1, 1, 1, 0.01, 0.01, 0.01])


class SensingNoise:
    """The seeded sensing noise of an episode: for each state published, per arm in
    :data:`ARMS` order, 7 joint values (rad) then 6 F/T values (N, N m), from one generator.

    Drawn :attr:`BLOCK` states at a time: the same numbers, in the same order, as drawing each
    state's when it goes out (a generator's variates do not depend on how many are asked for at
    once), for a fraction of the calls."""

    BLOCK = 1024
    _JOINTS, _FT = 7, len(_FT_NOISE_SCALE)
    _PER_ARM = _JOINTS + _FT

    def __init__(self, seed: int, joint_rad: float, ft_n: float):
        self._rng = np.random.default_rng([seed, 0x5E45])
        self._scale = np.tile(np.concatenate([np.full(self._JOINTS, joint_rad),
                                              ft_n * _FT_NOISE_SCALE]), len(ARMS))
        self._rows = np.zeros((0, len(self._scale)))
        self._next = 0

    def next_row(self) -> int:
        """The next state's row of :attr:`rows` (per arm in :data:`ARMS` order: its 7 joints'
        noise, rad, then its F/T's 6, N and N m), drawing a new block when it is used up."""
        self.ahead()
        self._next += 1
        return self._next - 1

    def ahead(self) -> tuple[np.ndarray, int, int]:
        """The block the next states' noise comes from, the next state's row in it and how
        many rows of it are left (drawing a new block when it is used up); :meth:`skip` then
        takes those used, as that many :meth:`next_row` would have."""
        if self._next == len(self._rows):
            self._rows = self._rng.standard_normal((self.BLOCK, len(self._scale))) * self._scale
            self._next = 0
        return self._rows, self._next, len(self._rows) - self._next

    def skip(self, n: int) -> None:
        """Take ``n`` rows of the block :meth:`ahead` gave."""
        if not 0 <= n <= len(self._rows) - self._next:
            raise ValueError(f"cannot take {n} rows: {len(self._rows) - self._next} are left")
        self._next += n

    @property
    def rows(self) -> np.ndarray:
        """The block of states' noise being drawn from (:meth:`next_row`)."""
        return self._rows

    def draw(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The next state's noise: per arm in :data:`ARMS` order, its joints' (rad) and its
        F/T's (N, N m)."""
        i = self.next_row()  # first: it may draw a new block
        row = self._rows[i]
        k, j = self._PER_ARM, self._JOINTS
        return [(row[k * i:k * i + j], row[k * i + j:k * (i + 1)]) for i in range(len(ARMS))]
