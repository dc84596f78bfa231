"""SE(3) geometric tracking controller and rotor allocation, vectorised over N drones.

Lee, Leok, McClamroch (2010), "Geometric tracking control of a quadrotor UAV on SE(3)", with
the desired angular velocity and angular acceleration fed forward from the reference jerk and snap
(as the Crazyflie firmware's Lee controller does). Every array has a leading drone axis N; one
call computes all drones, because a per-drone Python loop at 500 Hz is what makes simulators slow.
The law exists twice, with the same result to round-off: a vectorised numpy path (a fixed, small
number of numpy calls whatever N is; the reference) and, when numba is installed, one compiled
kernel for the common case (about 40 µs of numpy call overhead per tick become a few µs).

Pipeline per tick: position error → desired acceleration (tilt-limited) → desired attitude Rd →
feed-forward Ωd, Ω̇d from jerk/snap → moments → rotor thrusts by the inverse allocation with
priorities roll/pitch > collective thrust > yaw.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from mjswarm.flight.se3_kernel import se3_kernel
from mjswarm.flight.vehicle import GRAVITY, VehicleParams, default_vehicle

try:
    import numba
except ImportError:  # pragma: no cover - numba is a declared dependency; numpy path remains
    numba = None

HAVE_NUMBA = numba is not None
_VEE_A = np.array([7, 2, 3])  # flat indices of (Q21, Q02, Q10) in a row-major 3×3
_VEE_B = np.array([5, 6, 1])  # flat indices of (Q12, Q20, Q01)


def _quat_to_rot_matrix() -> np.ndarray:
    """Constant (16, 9) C with R.flat = (q ⊗ q).flat @ C for unit quaternions q = (w, x, y, z)."""
    c = np.zeros((4, 4, 3, 3))
    w, x, y, z = range(4)

    def put(r: int, col: int, terms: list[tuple[float, int, int]]) -> None:
        for coeff, a, b in terms:
            c[a, b, r, col] += coeff

    put(0, 0, [(1, w, w), (1, x, x), (-1, y, y), (-1, z, z)])
    put(1, 1, [(1, w, w), (-1, x, x), (1, y, y), (-1, z, z)])
    put(2, 2, [(1, w, w), (-1, x, x), (-1, y, y), (1, z, z)])
    put(0, 1, [(1, x, y), (1, y, x), (-1, w, z), (-1, z, w)])
    put(1, 0, [(1, x, y), (1, y, x), (1, w, z), (1, z, w)])
    put(0, 2, [(1, x, z), (1, z, x), (1, w, y), (1, y, w)])
    put(2, 0, [(1, x, z), (1, z, x), (-1, w, y), (-1, y, w)])
    put(1, 2, [(1, y, z), (1, z, y), (-1, w, x), (-1, x, w)])
    put(2, 1, [(1, y, z), (1, z, y), (1, w, x), (1, x, w)])
    return c.reshape(16, 9)


_QUAT_TO_ROT = _quat_to_rot_matrix()
# The same map into a (3, 5) row-major block [R | 0 | 0] (the controller's [R | jerk | snap]).
_QUAT_TO_RHS = np.zeros((16, 3, 5))
_QUAT_TO_RHS[:, :, 0:3] = _QUAT_TO_ROT.reshape(16, 3, 3)
_QUAT_TO_RHS = _QUAT_TO_RHS.reshape(16, 15)
_Q_COLS = np.array([5 * r + k for r in range(3) for k in range(3)])  # Q entries in a 3×5 block


def quat_to_rotation(quat: np.ndarray) -> np.ndarray:
    """Rotation matrices (body → world) from unit quaternions (w, x, y, z); (N, 4) → (N, 3, 3)."""
    n = quat.shape[0]
    return ((quat[:, :, None] * quat[:, None, :]).reshape(n, 16) @ _QUAT_TO_ROT).reshape(n, 3, 3)


def _check_array(value: object, name: str, shape: tuple[int, ...]) -> np.ndarray:
    """Float array of exactly ``shape`` with finite entries, else ValueError naming ``name``."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a numeric array of shape {shape}") from None
    if arr.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name}: contains non-finite values")
    return arr


@dataclass(frozen=True)
class Reference:
    """Desired flat outputs for N drones (validated: consistent shapes, finite values)."""

    pos: np.ndarray  # (N, 3) m
    vel: np.ndarray  # (N, 3) m/s
    acc: np.ndarray  # (N, 3) m/s²
    jerk: np.ndarray  # (N, 3) m/s³
    snap: np.ndarray  # (N, 3) m/s⁴
    yaw: np.ndarray  # (N,) rad

    def __post_init__(self) -> None:
        pos = np.asarray(self.pos)
        if pos.ndim != 2 or pos.shape[1] != 3 or pos.shape[0] == 0:
            raise ValueError(f"reference.pos: expected shape (N, 3) with N >= 1, got {pos.shape}")
        n = pos.shape[0]
        for name in ("pos", "vel", "acc", "jerk", "snap"):
            object.__setattr__(
                self, name, _check_array(getattr(self, name), f"reference.{name}", (n, 3))
            )
        object.__setattr__(self, "yaw", _check_array(self.yaw, "reference.yaw", (n,)))

    @property
    def n(self) -> int:
        """Number of drones."""
        return self.pos.shape[0]

    @staticmethod
    def hover(pos: np.ndarray, yaw: np.ndarray | None = None) -> Reference:
        """Hold ``pos`` (N, 3) m with zero derivatives and yaw ``yaw`` (N,) rad (default 0)."""
        pos = np.asarray(pos, dtype=float)
        if pos.ndim != 2 or pos.shape[1] != 3:
            raise ValueError(f"pos: expected shape (N, 3), got {pos.shape}")
        zeros = np.zeros_like(pos)
        yaw_arr = np.zeros(pos.shape[0]) if yaw is None else yaw
        return Reference(pos, zeros, zeros, zeros, zeros, yaw_arr)


@dataclass(frozen=True)
class Gains:
    """SE(3) controller gains, normalised so they carry over between vehicles.

    Position gains are mass-normalised (desired acceleration per metre / per m/s); attitude gains
    are J-normalised (KR = kR·J, KΩ = kOmega·J). Defaults: DESIGN §3 starting gains.
    """

    kx: tuple[float, float, float] = (6.5, 6.5, 15.0)  # 1/s², position
    kv: tuple[float, float, float] = (4.0, 4.0, 9.0)  # 1/s, velocity
    kR: tuple[float, float, float] = (544.0, 544.0, 544.0)  # 1/s², attitude
    kOmega: tuple[float, float, float] = (46.64, 46.64, 46.64)  # 1/s, angular velocity
    max_tilt: float = math.radians(45.0)  # rad, tilt limit of the desired thrust direction
    min_vertical_acc: float = 0.3 * GRAVITY  # m/s², floor on the desired vertical specific force
    # Feed-forward limits: references with more jerk or snap than the rotors can produce (full
    # differential thrust gives |Ω̇| ≈ 2·thrust_max·arm/J ≈ 590 rad/s², snap ≈ |Ω̇|·g ≈ 5,800
    # m/s⁴ for the default vehicle) saturate the motors through Ω̇d and lose tracking altogether
    # (plans of h < 0.1 s: jerk 250 m/s³, snap 17,000 m/s⁴). Beyond these, the feedback tracks.
    max_ff_jerk: float = 150.0  # m/s³, magnitude of the reference jerk fed forward into Ωd
    max_ff_snap: float = 3000.0  # m/s⁴, magnitude of the reference snap fed forward into Ω̇d

    def __post_init__(self) -> None:
        for name in ("kx", "kv", "kR", "kOmega"):
            vec = getattr(self, name)
            if len(vec) != 3 or not all(math.isfinite(g) and g > 0 for g in vec):
                raise ValueError(f"gains.{name}: expected 3 finite numbers > 0, got {vec!r}")
        if not 0.0 < self.max_tilt < math.pi / 2:
            raise ValueError(
                f"gains.max_tilt: expected a number in (0, π/2) rad, got {self.max_tilt}"
            )
        for name in ("max_ff_jerk", "max_ff_snap"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"gains.{name}: expected a finite number > 0, got {value!r}")
        if not 0.0 < self.min_vertical_acc < GRAVITY:
            raise ValueError(
                f"gains.min_vertical_acc: expected a number in (0, {GRAVITY}) m/s², "
                f"got {self.min_vertical_acc}"
            )


def allocate(wrench: np.ndarray, vehicle: VehicleParams | None = None) -> np.ndarray:
    """Rotor thrusts for desired wrenches, saturated to the rotor range by priority.

    Priorities: roll/pitch moments first (scaled down only if their spread alone exceeds the
    rotor range), then collective thrust (shifted as little as needed to fit), then yaw (given
    what headroom is left). Without saturation this equals ``wrench @ A⁻ᵀ``.

    Args:
        wrench: (N, 4) desired [T N, Mx N·m, My N·m, Mz N·m] in the body frame.
        vehicle: parameters; default the bundled cf2.

    Returns:
        (N, 4) N rotor thrusts M1..M4, within [thrust_min, thrust_max].
    """
    v = default_vehicle() if vehicle is None else vehicle
    wrench = np.asarray(wrench, dtype=float)
    if wrench.ndim != 2 or wrench.shape[1] != 4 or wrench.shape[0] == 0:
        raise ValueError(f"wrench: expected shape (N, 4) with N >= 1, got {wrench.shape}")
    if not np.isfinite(wrench).all():
        raise ValueError("wrench: contains non-finite values")
    return _Allocator(v)(wrench[:, 0], wrench[:, 1:])


class _Allocator:
    """Precomputed constants for :func:`allocate` (rotor-symmetric quadrotor geometry)."""

    def __init__(self, vehicle: VehicleParams) -> None:
        inv = vehicle.allocation_inv
        if not np.allclose(inv[:, 0], 0.25):
            raise ValueError("vehicle: allocation needs equal thrust shares per rotor")
        self.rp = np.ascontiguousarray(inv[:, 1:3].T)  # (2, 4): (Mx, My) → rotor thrusts
        self.yaw_sign = np.sign(inv[:, 3])  # (4,)
        self.yaw_gain = float(np.abs(inv[0, 3]))  # rotor thrust per N·m of yaw
        self.fmin = vehicle.thrust_min
        self.fmax = vehicle.thrust_max
        self.width = vehicle.thrust_max - vehicle.thrust_min
        self.mid = 0.5 * (vehicle.thrust_max + vehicle.thrust_min)
        self.inv_t = np.ascontiguousarray(inv.T)  # (4, 4): wrench row → rotor thrust row

    def fast(self, wrench: np.ndarray) -> np.ndarray:
        """Rotor thrusts (N, 4) for wrenches (N, 4); priority logic only if a rotor saturates."""
        f = wrench @ self.inv_t
        if f.max() <= self.fmax and f.min() >= self.fmin:
            return f
        return self(wrench[:, 0], wrench[:, 1:])

    def __call__(self, thrust: np.ndarray, moment: np.ndarray) -> np.ndarray:
        """Rotor thrusts (N, 4) N from collective thrust (N,) N and body moments (N, 3) N·m."""
        d = moment[:, :2] @ self.rp  # (N, 4) roll/pitch differential
        dmax = d.max(axis=1)
        dmin = d.min(axis=1)
        scale = np.minimum(1.0, self.width / np.maximum(dmax - dmin, 1e-12))
        d *= scale[:, None]
        dmax *= scale
        dmin *= scale
        base = np.minimum(np.maximum(0.25 * thrust, self.fmin - dmin), self.fmax - dmax)
        f = d + base[:, None]
        mz = moment[:, 2]
        direction = np.sign(mz)[:, None] * self.yaw_sign  # (N, 4): rotor pushed up (+) or down
        room = np.where(direction > 0, self.fmax - f, f - self.fmin).min(axis=1)
        yaw = np.minimum(np.abs(mz) * self.yaw_gain, np.maximum(room, 0.0))
        f += direction * yaw[:, None]
        return np.minimum(np.maximum(f, self.fmin), self.fmax)


def _levi_civita() -> np.ndarray:
    """ε[i, j, k] with a × b = Σ_ij a_i b_j ε[i, j, :]."""
    eps = np.zeros((3, 3, 3))
    for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        eps[i, j, k] = 1.0
        eps[j, i, k] = -1.0
    return eps


_EPS = _levi_civita()


def _within_feedforward(jerk: np.ndarray, snap: np.ndarray, jmax2: float, smax2: float) -> bool:
    """True if every drone's ‖jerk‖² <= jmax2 and ‖snap‖² <= smax2 (False on NaN).

    For C-ordered (N, 3) rows: the squares are summed as np.einsum("nd,nd->n") sums them in
    numpy's baseline build, (x₀² + x₂²) + x₁² (two lanes), so the test sees the same bits.
    """
    for i in range(jerk.shape[0]):
        j2 = (jerk[i, 0] * jerk[i, 0] + jerk[i, 2] * jerk[i, 2]) + jerk[i, 1] * jerk[i, 1]
        s2 = (snap[i, 0] * snap[i, 0] + snap[i, 2] * snap[i, 2]) + snap[i, 1] * snap[i, 1]
        if not (j2 <= jmax2 and s2 <= smax2):
            return False
    return True


if HAVE_NUMBA:
    _within_feedforward = numba.njit(cache=True, fastmath=False, nogil=True)(_within_feedforward)


class SE3Controller:
    """Lee SE(3) tracking controller for N drones of one vehicle type.

    Call it with the swarm's state and a :class:`Reference`; it returns rotor thrusts (N, 4) N.
    ``feedforward=False`` drops the jerk/snap feed-forward of Ωd and Ω̇d (for comparison).

    ``compiled`` (default: whenever numba is installed) runs the law as one compiled kernel;
    ``compiled=False`` forces the vectorised numpy path (same results to round-off).

    For speed every linear map is folded into constant matrices: the desired acceleration is
    ``[p, v, p_d, v_d, a_d, 1] @ K`` and the moment is ``F @ G`` with features
    ``F = [vec(Rdᵀ R), Ω, Ωd_b, Ω̇d_b, Ω ⊗ Ω, Ω ⊗ Ωd_b]`` (Ωd_b = Rᵀ Rd Ωd), so one tick costs a
    few dozen numpy calls whatever N is.
    """

    def __init__(
        self,
        n: int,
        vehicle: VehicleParams | None = None,
        gains: Gains | None = None,
        feedforward: bool = True,
        compiled: bool | None = None,
    ) -> None:
        if compiled and not HAVE_NUMBA:
            raise ValueError("compiled: numba is not installed")
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise ValueError(f"n: expected an integer number of drones >= 1, got {n!r}")
        self.n = int(n)
        self.vehicle = default_vehicle() if vehicle is None else vehicle
        self.gains = Gains() if gains is None else gains
        self.feedforward = bool(feedforward)
        v, g = self.vehicle, self.gains
        self._alloc = _Allocator(v)
        self._mass = v.mass
        self._tan_tilt = math.tan(g.max_tilt)
        self._cos_tilt = math.cos(g.max_tilt)
        self._az_min = g.min_vertical_acc
        kx, kv = np.diag(g.kx), np.diag(g.kv)
        # acc = a_d + g e3 − kx (p − p_d) − kv (v − v_d) = [p, v, p_d, v_d, a_d, 1] @ K
        self._K = np.vstack([-kx, -kv, kx, kv, np.eye(3), [[0.0, 0.0, GRAVITY]]])
        self._ones = np.ones((self.n, 1))
        J = np.asarray(v.inertia, dtype=float)
        kR, kW = np.asarray(g.kR, dtype=float), np.asarray(g.kOmega, dtype=float)
        vee = np.zeros((9, 3))  # e_R = vec(Q) @ vee for Q = Rdᵀ R
        for k, (a, b) in enumerate(zip(_VEE_A, _VEE_B, strict=True)):
            vee[a, k], vee[b, k] = 0.5, -0.5
        gyro = _EPS * J[None, :, None]  # Ω × JΩ
        cross_j = _EPS * J[None, None, :]  # J (Ω × w)
        self._G = np.vstack(
            [
                vee * (-kR * J),  # −KR e_R
                np.diag(-kW * J),  # −KΩ Ω
                np.diag(kW * J),  # +KΩ Ωd_b
                np.diag(J),  # +J Ω̇d_b
                gyro.reshape(9, 3),  # +Ω × JΩ
                -cross_j.reshape(9, 3),  # −J (Ω × Ωd_b)
            ]
        )
        self._ecross = _EPS.reshape(9, 3)
        # Feature layout (36 + 6 columns): [P (3×5, row-major) | Ω | Ωd_b | Ω̇d_b | Ω ⊗ (Ω, Ωd_b)]
        # with P = Rdᵀ [R | jerk | snap]: its jerk/snap columns get zero rows in G, so the batched
        # matmul writes straight into the features (no copies); preallocated views cut calls.
        g_rows = np.zeros((42, 3))
        g_rows[_Q_COLS] = self._G[0:9]
        g_rows[15:42] = self._G[9:36]
        self._G = g_rows
        n = self.n
        self._feat = np.zeros((n, 42))
        self._feat_p = self._feat[:, 0:15].reshape(n, 3, 5)  # views into _feat
        self._feat_q = self._feat_p[:, :, 0:3]  # Q = Rdᵀ R
        self._feat_w = self._feat[:, 15:18]  # Ω
        self._feat_wd = self._feat[:, 18:24].reshape(n, 2, 3)  # Ωd_b, Ω̇d_b
        self._feat_outer = self._feat[:, 24:42].reshape(n, 3, 6)  # Ω ⊗ (Ω, Ωd_b)
        self._feat_pair = self._feat[:, None, 15:21]  # (Ω, Ωd_b) as (N, 1, 6)
        for view in (self._feat_p, self._feat_wd, self._feat_outer, self._feat_pair):
            assert np.shares_memory(view, self._feat)
        self._rdt = np.zeros((n, 3, 3))  # Rdᵀ: rows are the desired body axes
        self._rhs = np.zeros((n, 3, 5))  # [R | jerk | snap]
        self._rot = self._rhs[:, :, 0:3]  # R, written in place by the quaternion map
        self._rhs15 = self._rhs.reshape(n, 15)
        assert np.shares_memory(self._rhs15, self._rhs)
        self._coef = np.zeros((n, 2, 3))  # rows Ωd c, Ω̇d c in the desired frame: (−v_y, v_x, 0)
        self._wrench = np.zeros((n, 4))
        self.compiled = HAVE_NUMBA if compiled is None else bool(compiled)
        self._consts = np.array(
            [
                v.mass,
                self._cos_tilt,
                self._tan_tilt,
                self._az_min,
                float(self.feedforward),
                v.thrust_min,
                v.thrust_max,
            ]
        )

    def _limit_feedforward(self, ref: Reference) -> Reference:
        """``ref`` with jerk and snap scaled down to the gains' feed-forward limits (if over)."""
        jerk, snap = ref.jerk, ref.snap
        jmax, smax = self.gains.max_ff_jerk, self.gains.max_ff_snap
        if self.compiled and jerk.flags.c_contiguous and snap.flags.c_contiguous:
            if _within_feedforward(jerk, snap, jmax * jmax, smax * smax):
                return ref
        j2 = np.einsum("nd,nd->n", jerk, jerk)
        s2 = np.einsum("nd,nd->n", snap, snap)
        if j2.max() <= jmax * jmax and s2.max() <= smax * smax:
            return ref
        jerk = jerk * np.minimum(1.0, jmax / np.sqrt(np.maximum(j2, 1e-300)))[:, None]
        snap = snap * np.minimum(1.0, smax / np.sqrt(np.maximum(s2, 1e-300)))[:, None]
        return dataclasses.replace(ref, jerk=jerk, snap=snap)

    @property
    def last_wrench(self) -> np.ndarray:
        """Desired [T, Mx, My, Mz] of the last call, before saturation; (N, 4) N and N·m."""
        return self._wrench.copy()

    def __call__(
        self,
        pos: np.ndarray,
        vel: np.ndarray,
        quat: np.ndarray,
        omega: np.ndarray,
        ref: Reference,
    ) -> np.ndarray:
        """Rotor thrusts for the current state.

        Args:
            pos: (N, 3) m world position.
            vel: (N, 3) m/s world velocity.
            quat: (N, 4) body → world unit quaternion (w, x, y, z).
            omega: (N, 3) rad/s body-frame angular velocity.
            ref: desired flat outputs for the same N drones.

        Returns:
            (N, 4) N rotor thrusts M1..M4 within the vehicle's range.
        """
        n = self.n
        if ref.pos.shape[0] != n:
            raise ValueError(f"ref: expected a reference for {n} drones, got {ref.pos.shape[0]}")
        ref = self._limit_feedforward(ref)
        if self.compiled:
            wrench, f = self._wrench, np.empty((n, 4))
            saturated = se3_kernel(
                pos, vel, quat, omega, ref.pos, ref.vel, ref.acc, ref.jerk, ref.snap, ref.yaw,
                self._K, self._G, self._alloc.inv_t, self._consts, wrench, f,
            )  # fmt: skip
            return self._alloc(wrench[:, 0], wrench[:, 1:]) if saturated else f
        rhs = self._rhs
        outer = (quat[:, :, None] * quat[:, None, :]).reshape(n, 16)
        np.matmul(outer, _QUAT_TO_RHS, out=self._rhs15)
        rot = self._rot  # (N, 3, 3), a view of rhs[:, :, :3]

        # Desired specific force (m/s²); tilt-limited only when some drone needs it.
        acc = np.concatenate((pos, vel, ref.pos, ref.vel, ref.acc, self._ones), axis=1) @ self._K
        cinv = 1.0 / np.sqrt(np.einsum("ij,ij->i", acc, acc))
        rdt = self._rdt
        zd = np.multiply(acc, cinv[:, None], out=rdt[:, 2])
        if zd[:, 2].min() < self._cos_tilt or acc[:, 2].min() < self._az_min:
            cinv = 1.0 / self._limit_tilt(acc)
            np.multiply(acc, cinv[:, None], out=zd)

        # Desired attitude Rd = [xd yd zd]: zd along the force, heading from the reference yaw.
        cy = np.cos(ref.yaw)
        sy = np.sin(ref.yaw)
        z1, z2, z3 = zd.T
        w = z1 * sy - z2 * cy
        inv = 1.0 / np.sqrt(z3 * z3 + w * w)
        z3 = z3 * inv
        yd = rdt[:, 1]
        np.multiply(z3, sy, out=yd[:, 0])
        np.negative(yd[:, 0], out=yd[:, 0])
        np.multiply(z3, cy, out=yd[:, 1])
        np.multiply(w, inv, out=yd[:, 2])
        np.matmul((yd[:, :, None] * zd[:, None, :]).reshape(n, 9), self._ecross, out=rdt[:, 0])

        feat = self._feat
        if self.feedforward:
            rhs[:, :, 3] = ref.jerk
            rhs[:, :, 4] = ref.snap
            prod = np.matmul(rdt, rhs, out=self._feat_p)  # (N, 3, 5): [Rdᵀ R | Rdᵀ j | Rdᵀ s]
            jb = prod[:, :, 3]
            # Ωd = (−jb_y, jb_x, 0)/c, Ω̇d = perm(sb − 2 ċ jb / c)/c with ċ = zd·j (= jb_z).
            prod[:, :, 4] -= jb * (jb[:, 2] * (cinv + cinv))[:, None]  # sb → ab
            pair = prod[:, :, 3:5]  # (N, 3, 2): jb, ab
            coef = self._coef
            np.multiply(pair[:, 1], -cinv[:, None], out=coef[:, :, 0])
            np.multiply(pair[:, 0], cinv[:, None], out=coef[:, :, 1])
            np.matmul(coef, self._feat_q, out=self._feat_wd)  # Rᵀ Rd Ωd, Rᵀ Rd Ω̇d (rows)
        else:
            np.matmul(rdt, rot, out=self._feat_q)
        self._feat_w[:] = omega
        np.multiply(omega[:, :, None], self._feat_pair, out=self._feat_outer)
        wrench = self._wrench
        np.matmul(feat, self._G, out=wrench[:, 1:])
        np.multiply(np.einsum("ij,ij->i", acc, rot[:, :, 2]), self._mass, out=wrench[:, 0])
        return self._alloc.fast(wrench)

    def _limit_tilt(self, acc: np.ndarray) -> np.ndarray:
        """Floor the vertical and cap the tilt of ``acc`` (N, 3) in place; returns |acc| (N,)."""
        az = np.maximum(acc[:, 2], self._az_min)
        acc[:, 2] = az
        h2 = acc[:, 0] * acc[:, 0] + acc[:, 1] * acc[:, 1]
        lim = az * self._tan_tilt
        acc[:, :2] *= (lim / np.sqrt(np.maximum(h2, lim * lim)))[:, None]  # ≤ 1
        return np.sqrt((acc * acc).sum(axis=1))
