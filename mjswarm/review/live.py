"""Watching a mission as it flies: a Rerun viewer fed while it flies, or MuJoCo's passive viewer.

- :class:`RerunLive` streams the mission to a Rerun viewer, spawned (``--spawn``) or already open
  (``--connect ADDR``): the static scene first, then every :data:`CHUNK_S` of sim time the new
  pose samples, separation and distance series, committed plans and events, with
  ``send_columns`` on a stream of its own (the layout is the recording's). The ``.rrd`` written at
  the end (:mod:`mjswarm.review.record`) is another stream and does not change.
- :class:`PassiveViewer` opens ``mujoco.viewer.launch_passive`` on the mission's model and syncs
  it in sim time: after each step it sleeps until the wall clock has caught up with sim time
  (a mission that computes slower than real time is shown as fast as it computes).

Both only read the mission's state: the flight, and its result, are the same with or without them
(a test compares). :func:`check_live` refuses, before anything flies, what cannot work here:
no display for a window, no Rerun viewer executable, no viewer listening at ``--connect``.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import socket
import sys
import time
import uuid
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any
from urllib.parse import urlsplit

from mjswarm import stop
from mjswarm.errors import ConfigError

if TYPE_CHECKING:
    from mjswarm.flight.sim import Swarm
    from mjswarm.review.trace import MissionTrace, TraceBuffer

LOG = logging.getLogger(__name__)
CHUNK_S = 0.2  # s of sim time between two sends to the live viewer
PATH_S = 1.0  # s of sim time between two updates of the flown paths (each resends the whole path)
SYNC_S = 1.0 / 60.0  # s of sim time between two syncs of the passive viewer (60 frames/s)
DEFAULT_PORT = 9876  # the Rerun viewer's gRPC port


def has_display() -> bool:
    """True when a window can be opened: not Linux/BSD, or DISPLAY / WAYLAND_DISPLAY is set."""
    if sys.platform.startswith(("linux", "freebsd", "openbsd", "netbsd")):
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


def rerun_viewer() -> str | None:
    """Path of the ``rerun`` viewer executable (the one rerun-sdk ships, else on PATH), or None."""
    try:
        import rerun_cli

        shipped = Path(rerun_cli.__file__).parent / ("rerun.exe" if os.name == "nt" else "rerun")
        if shipped.is_file():
            return str(shipped)
    except ImportError:
        pass
    return shutil.which("rerun")


def connect_url(addr: str) -> str:
    """The gRPC URL of ``--connect ADDR``: ``HOST:PORT``, ``HOST`` (port 9876) or a full URL.

    Raises:
        ConfigError: not an address.
    """
    text = addr.strip()
    if "://" in text:
        parts = urlsplit(text)
        if parts.scheme not in ("rerun", "rerun+http", "rerun+https") or not parts.hostname:
            raise ConfigError(
                f"--connect {addr}: expected HOST:PORT or rerun+http://HOST:PORT/proxy"
            )
        return text
    host, sep, port = text.rpartition(":")
    if not sep:
        host, port = text, str(DEFAULT_PORT)
    if not host or not port.isdigit() or not 0 < int(port) < 65536 or any(c in host for c in "/ "):
        raise ConfigError(f"--connect {addr}: expected HOST:PORT, e.g. 127.0.0.1:9876")
    return f"rerun+http://{host}:{int(port)}/proxy"


def _probe(url: str, timeout: float = 2.0) -> None:
    parts = urlsplit(url)
    port = parts.port or (443 if parts.scheme == "rerun+https" else DEFAULT_PORT)
    try:
        with socket.create_connection((parts.hostname, port), timeout=timeout):
            return
    except OSError as err:
        reason = err.strerror or type(err).__name__
        raise ConfigError(
            f"--connect: no Rerun viewer listening at {parts.hostname}:{port} ({reason}); "
            "start one with: rerun"
        ) from None


def check_live(spawn: bool, connect: str | None, viewer: bool) -> str | None:
    """Refuse, before anything flies, a live view that cannot work here; the URL of --connect.

    Raises:
        ConfigError: one line naming the problem.
    """
    url = None
    if connect is not None:
        url = connect_url(connect)
        _probe(url)
    if spawn:
        if not has_display():
            raise ConfigError(
                "--spawn: no display (DISPLAY and WAYLAND_DISPLAY are unset) to open the Rerun "
                "viewer in; review the recording later, or --connect to a viewer elsewhere"
            )
        if rerun_viewer() is None:
            raise ConfigError("--spawn: no Rerun viewer executable (pip install rerun-sdk)")
    if viewer:
        if not has_display():
            raise ConfigError(
                "--viewer: no display (DISPLAY and WAYLAND_DISPLAY are unset) for MuJoCo's "
                "viewer; use --record and review the .rrd, or run under xvfb-run"
            )
        if sys.platform == "darwin" and "mjpython" not in Path(sys.executable).name:
            raise ConfigError("--viewer on macOS: run the command with mjpython, not python")
    return url


class RerunLive:
    """Streams a mission to a Rerun viewer while it flies (spawned, or at ``url``)."""

    def __init__(self, url: str | None = None, spawn: bool = False) -> None:
        self.url, self.spawn = url, spawn
        self.rec: Any = None
        self._trace: TraceBuffer | None = None
        self._sent = (0, 0, 0)  # samples, plans, events sent
        self._next = 0.0
        self._next_path = 0.0

    def started(self, trace: TraceBuffer, swarm: Swarm) -> None:
        """Open the stream and send the static scene."""
        import rerun as rr

        from mjswarm.review.record import (
            APPLICATION_ID,
            _send_drones,
            _send_scene,
            recording_blueprint,
        )

        self._trace = trace
        first = trace.finish()
        self.rec = rr.RecordingStream(
            APPLICATION_ID, recording_id=str(uuid.uuid4()), send_properties=False
        )
        blueprint = recording_blueprint(first)
        if self.spawn:
            rr.spawn(
                executable_path=rerun_viewer(), default_blueprint=blueprint, recording=self.rec
            )
        else:
            self.rec.connect_grpc(self.url, default_blueprint=blueprint)
        self.rec.send_recording_name(f"{first.name} (live)")
        _send_scene(self.rec, first)
        _send_drones(self.rec, _samples(first, 0, 0))  # the static bodies: no samples yet
        self._next = CHUNK_S

    def stepped(self, t: float) -> None:
        """Every CHUNK_S of sim time, send what is new."""
        if t + 1e-9 >= self._next:
            self._next += CHUNK_S
            self._send(self._trace.finish())

    def finished(self, trace: MissionTrace, result: dict[str, Any]) -> None:
        """Send the rest and the result, then close the stream (the viewer keeps it)."""
        from mjswarm.review.record import _send_documents

        self._send(trace, final=True)
        _send_documents(self.rec, trace, json.dumps(result, indent=2, sort_keys=True, default=str))
        self.rec.flush(timeout_sec=10.0)
        self.rec.disconnect()

    def close(self) -> None:
        """Nothing left to do (the stream was closed when the mission finished)."""

    def _send(self, snap: MissionTrace, final: bool = False) -> None:
        import numpy as np
        import rerun as rr

        from mjswarm.review.record import _RED, _palette, _send_events, _send_series, _times
        from mjswarm.review.record import drone_entity as ent

        k0, p0, e0 = self._sent
        k, p, e = snap.n_samples, len(snap.plans), len(snap.events)
        colors = _palette(snap.n_drones)
        if k > k0:
            chunk = _samples(snap, k0, k)
            times = _times(chunk)
            q_xyzw = chunk.quat[..., [1, 2, 3, 0]]  # MuJoCo w,x,y,z -> Rerun x,y,z,w
            for i in range(snap.n_drones):
                self.rec.send_columns(
                    f"world/drones/{ent(i)}",
                    indexes=times,
                    columns=rr.Transform3D.columns(
                        translation=chunk.pos[:, i], quaternion=q_xyzw[:, i]
                    ),
                )
            _send_series(self.rec, chunk)
        if k > k0 and (final or snap.time[-1] + 1e-9 >= self._next_path):
            self._next_path = snap.time[-1] + PATH_S
            for i in range(snap.n_drones):  # the flown path so far (replaced, not appended)
                self.rec.log(
                    f"world/flown/{ent(i)}",
                    rr.LineStrips3D([snap.pos[:, i]], colors=colors[i : i + 1], radii=0.012),
                    static=True,
                )
        for plan in snap.plans[p0:p]:
            where = "rejected" if plan.rejected else "plans"
            color = _RED if plan.rejected else tuple(colors[plan.drone])
            self.rec.set_time("sim_time", duration=float(plan.time))
            self.rec.log(
                f"world/{where}/{ent(plan.drone)}",
                rr.LineStrips3D([np.asarray(plan.points)], colors=[color], radii=0.02),
            )
        if e > e0:
            _send_events(self.rec, replace(snap, events=snap.events[e0:e]))
        self._sent = (k, p, e)


_SAMPLED = ("time", "step", "pos", "quat", "vel", "thrust", "ref_pos", "min_separation")


def _samples(trace: MissionTrace, k0: int, k: int) -> MissionTrace:
    """``trace`` with only the samples k0..k-1 and no plans or events."""
    return replace(trace, **{f: getattr(trace, f)[k0:k] for f in _SAMPLED}, plans=(), events=())


class PassiveViewer:
    """MuJoCo's passive viewer on the mission's model, synced in sim time (real-time pace).

    The drones are a few centimetres across, so the viewer's own scene is decorated (drawn only,
    not part of the model): each drone's d_min/2 sphere in its colour, its goal and its straight
    start→goal path.
    """

    def __init__(self) -> None:
        self.handle: Any = None
        self.swarm: Any = None
        self._t0 = 0.0
        self._next = 0.0

    def started(self, trace: TraceBuffer, swarm: Swarm) -> None:
        """Open the window on the swarm's model and data."""
        import mujoco.viewer
        import numpy as np

        self.handle = mujoco.viewer.launch_passive(
            swarm.model, swarm.data, show_left_ui=False, show_right_ui=False
        )
        from mjswarm.review.record import _palette

        scene = trace.finish()
        self.swarm, self._scene = swarm, scene
        self._rgba = _palette(scene.n_drones) / 255.0
        points = np.concatenate([scene.starts, scene.goals])
        with self.handle.lock():
            self.handle.cam.lookat[:] = points.mean(axis=0)
            self.handle.cam.distance = 1.5 + 1.1 * float(np.ptp(points, axis=0).max())
            self.handle.cam.elevation = -40.0
            self.handle.cam.azimuth = 120.0
        self._decorate()
        self._t0 = time.perf_counter()

    def stepped(self, t: float) -> None:
        """At 60 frames per second of sim time: wait for the wall clock, then redraw."""
        if t + 1e-9 < self._next or self.handle is None:
            return
        self._next += SYNC_S
        if not self.handle.is_running():  # the window was closed: fly on without it
            self.handle = None
            return
        lag = t - (time.perf_counter() - self._t0)
        if lag > 0:
            stop.sleep(lag)
        self._decorate()
        self.handle.sync()

    def _decorate(self) -> None:
        """Draw the d_min/2 spheres at the drones, the goals and the straight paths."""
        import mujoco
        import numpy as np

        sc, n = self._scene, self._scene.n_drones
        pos = np.asarray(self.swarm.data.qpos).reshape(n, 7)[:, :3]  # read, never written
        eye = np.eye(3).reshape(-1)
        with self.handle.lock():
            scn = self.handle.user_scn
            scn.ngeom = 0
            for i in range(n):
                if scn.ngeom + 3 > scn.maxgeom:
                    break
                rgba = self._rgba[i].copy()
                for kind, size, where, alpha in (
                    (mujoco.mjtGeom.mjGEOM_SPHERE, [0.5 * sc.d_min, 0, 0], pos[i], 0.45),
                    (mujoco.mjtGeom.mjGEOM_BOX, [0.06, 0.06, 0.06], sc.goals[i], 0.9),
                ):
                    rgba[3] = alpha
                    g = scn.geoms[scn.ngeom]
                    mujoco.mjv_initGeom(g, kind, np.asarray(size, float), where, eye, rgba)
                    scn.ngeom += 1
                rgba[3] = 0.6
                g = scn.geoms[scn.ngeom]
                mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3),
                                    eye, rgba)  # fmt: skip
                mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_LINE, 2.0, sc.starts[i], sc.goals[i])
                scn.ngeom += 1

    def finished(self, trace: MissionTrace, result: dict[str, Any]) -> None:
        """Draw the final state."""
        if self.handle is not None and self.handle.is_running():
            self.handle.sync()

    def close(self) -> None:
        """Close the window (on a terminal, once the user has closed it: the final state stays)."""
        if self.handle is None:
            return
        if sys.stdin is not None and sys.stdin.isatty() and self.handle.is_running():
            print("mission over: close the viewer window to exit", file=sys.stderr)
            while self.handle.is_running():
                stop.sleep(0.1)
        self.handle.close()
        self.handle = None


class Watches:
    """Several watchers as one (each called in turn)."""

    def __init__(self, watches: Sequence[Any]) -> None:
        self.watches = list(watches)

    def started(self, trace: TraceBuffer, swarm: Swarm) -> None:
        """Start each."""
        for w in self.watches:
            w.started(trace, swarm)

    def stepped(self, t: float) -> None:
        """Step each."""
        for w in self.watches:
            w.stepped(t)

    def finished(self, trace: MissionTrace, result: dict[str, Any]) -> None:
        """Finish each."""
        for w in self.watches:
            w.finished(trace, result)

    def close(self) -> None:
        """Close each."""
        for w in self.watches:
            w.close()
