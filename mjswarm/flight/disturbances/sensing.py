"""What the drones see: the controller's noisy, late state and the planner's late or lost commits.

:class:`StateSensor` gives the controller position and velocity ``latency`` old (rounded to
physics steps; the oldest state until that much has been flown) plus white Gaussian noise of the
given standard deviation per axis. Attitude and body rates stay exact (the onboard IMU estimate is
fast and good). The mission's monitors (contact, arrival, deadlock) always use the true state.

:class:`CommitLink` is the mission-side hook for the planner's view of the others' commits: a
commit that drone j publishes at t reaches drone i at t + ``commit_delay``, or never, with
probability ``commit_drop`` (independently per receiver); until a newer one arrives, i plans
against the last commit of j it received. The commit check at publication still compares against
what j has really published since, so a stale view costs rejected plans, not separation.
"""

from __future__ import annotations

import numpy as np

NOISE_BLOCK = 500  # noise samples drawn at once (1 s at 500 Hz): one generator call, not 500


class StateSensor:
    """Position and velocity as the controller sees them: delayed by whole steps, plus noise.

    Args:
        n: drones.
        position_noise: m, standard deviation per axis.
        velocity_noise: m/s, standard deviation per axis.
        delay_steps: physics steps of latency (0: the current state).
        rng: the seeded generator of the noise.
    """

    def __init__(
        self,
        n: int,
        position_noise: float,
        velocity_noise: float,
        delay_steps: int,
        rng: np.random.Generator,
    ) -> None:
        self.sigma = np.repeat([position_noise, velocity_noise], 3)  # (6,) m, m/s
        self.noisy = bool(np.any(self.sigma > 0))
        self.delay = int(delay_steps)
        self.history = np.zeros((self.delay + 1, n, 6))  # ring of true (pos, vel)
        self.filled = 0
        self.head = 0
        self.rng = rng
        self.out = np.zeros((n, 6))
        self.noise = np.zeros((0, n, 6))  # a block of scaled noise samples, used in order
        self.noise_index = 0

    def __call__(self, pos: np.ndarray, vel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Record the true (N, 3) m, (N, 3) m/s state; return what the controller sees now."""
        size = self.delay + 1
        self.head = (self.head + 1) % size
        slot = self.history[self.head]
        slot[:, :3] = pos
        slot[:, 3:] = vel
        self.filled = min(self.filled + 1, size)
        oldest = self.history[(self.head - self.filled + 1) % size]  # `delay` steps ago or first
        if self.noisy:
            if self.noise_index == len(self.noise):
                shape = (NOISE_BLOCK, *self.out.shape)
                self.noise = self.sigma * self.rng.standard_normal(shape)
                self.noise_index = 0
            np.add(oldest, self.noise[self.noise_index], out=self.out)
            self.noise_index += 1
        else:
            np.copyto(self.out, oldest)
        return self.out[:, :3], self.out[:, 3:]


class CommitLink:
    """Which version of every other drone's commit each drone has received (mission-side hook).

    Args:
        n: drones.
        delay: s from publication to reception.
        drop: probability that one receiver never gets one publication.
        rng: the seeded generator of the losses.
    """

    def __init__(self, n: int, delay: float, drop: float, rng: np.random.Generator) -> None:
        self.n = n
        self.delay = float(delay)
        self.drop = float(drop)
        self.rng = rng
        self.seen = np.zeros((n, n), dtype=int)  # [i, j]: version of j's commit i plans against
        self.in_flight: list[tuple[float, int, int, int]] = []  # (arrival s, receiver, sender, v)

    def publish(self, sender: int, version: int, t: float) -> None:
        """Drone ``sender`` published commit ``version`` at sim time ``t`` (s)."""
        lost = self.rng.random(self.n) < self.drop
        for i in range(self.n):
            if i != sender and not lost[i]:
                self.in_flight.append((t + self.delay, i, sender, version))
        self.seen[sender, sender] = version

    def view(self, receiver: int, t: float) -> np.ndarray:
        """(N,) int: the version of each drone's commit that ``receiver`` knows at time t (s)."""
        keep = []
        for msg in self.in_flight:
            arrival, i, j, v = msg
            if arrival <= t + 1e-9:
                self.seen[i, j] = max(self.seen[i, j], v)
            else:
                keep.append(msg)
        self.in_flight = keep
        return self.seen[receiver].copy()
