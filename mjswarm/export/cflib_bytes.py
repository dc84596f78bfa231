"""The export's pieces as cflib packs them for the Crazyflie's trajectory memory (no radio).

cflib (the ``crazyflie`` extra, ``pip install .[crazyflie]``) serialises a trajectory as its
``Poly4D`` pieces, each ``x, y, z, yaw`` coefficients then the duration, little-endian float32
(``TrajectoryMemory.write_data``). :func:`cflib_bytes` runs that serialisation on the rows of an
export and returns the bytes it would send; :func:`poly4d_bytes` is the same layout from the
float32 rows directly, so the two can be compared bit for bit.
"""

from __future__ import annotations

import numpy as np

from mjswarm.export.firmware import MEMORY_BYTES, PP_SIZE


class _ByteSink:
    """Takes the bytes cflib hands to its memory handler, where the radio link would be."""

    def __init__(self) -> None:
        self.data = b""

    def write(self, mem: object, addr: int, data: bytes, flush_queue: bool = False) -> None:
        """Keep ``data`` (what cflib would write at ``addr``)."""
        self.data = bytes(data)


def cflib_bytes(rows: np.ndarray) -> bytes:
    """Bytes cflib's ``TrajectoryMemory.write_data`` produces for float32 pieces ``rows``.

    Raises:
        ImportError: cflib is not installed (``pip install .[crazyflie]``).
    """
    from cflib.crazyflie.mem import MemoryElement
    from cflib.crazyflie.mem.trajectory_memory import Poly4D, TrajectoryMemory

    sink = _ByteSink()
    mem = TrajectoryMemory(id=0, type=MemoryElement.TYPE_TRAJ, size=MEMORY_BYTES, mem_handler=sink)
    for row in np.asarray(rows, dtype=np.float32):
        polys = [Poly4D.Poly([float(v) for v in row[1 + a * PP_SIZE : 1 + (a + 1) * PP_SIZE]])
                 for a in range(4)]  # fmt: skip
        mem.trajectory.append(Poly4D(float(row[0]), *polys))
    mem.write_data(lambda *_: None)
    return sink.data


def poly4d_bytes(rows: np.ndarray) -> bytes:
    """The firmware's ``poly4d`` layout of float32 ``rows``: coefficients, then the duration."""
    r = np.asarray(rows, dtype=np.float32)
    return np.concatenate((r[:, 1:], r[:, :1]), axis=1).astype("<f4").tobytes()
