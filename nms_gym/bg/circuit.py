"""The basal-ganglia circuit in time: a batched stepper (:class:`BGCircuit`) and a simulator (:func:`simulate_bg`).

Both run the same compiled integrator (:func:`nms_gym.bg._kernel.advance`): a fixed-step delay-differential
integration with ring buffers (exponential Euler, the delayed inputs averaged over each step), vectorised over a
trailing environment axis. With the same ``dt``, seed, cortex and stimulation, :func:`simulate_bg` and a
:class:`BGCircuit` stepped one control period at a time give the same numbers bit for bit.

Rates are in spikes/s, times in s.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import brentq

from nms_gym._limits import check_recording
from nms_gym.bg import _kernel as K
from nms_gym.bg.params import DBS, MAX_RATE, NUCLEI, BGParams

__all__ = [
    "RATE_NAMES",
    "BGCircuit",
    "BGDivergenceError",
    "LinearStability",
    "equilibrium",
    "linear_stability",
    "simulate_bg",
]

RATE_NAMES = (*NUCLEI, "STN_out")
"""Keys of the rate dictionaries: the six populations (``"STN"`` is the somatic rate) and ``"STN_out"``, the STN's
efferent rate seen by GPe and GPi (equal to ``"STN"`` without stimulation)."""

_RELAX_DT = 0.001  # s, step of the delay-free relaxation used to find the equilibrium
_CONTROL_DT = 0.02  # s, the envs' control period


class BGDivergenceError(FloatingPointError):
    """The circuit's state became non-finite (reported with the time, environment and population)."""


def _row(name: str, value: ArrayLike, n_envs: int, n_ch: int) -> np.ndarray:
    """``value`` (scalar, (n_ch,) or (n_envs, n_ch)) as a finite float64 array (n_envs, n_ch)."""
    a = np.asarray(value, dtype=np.float64)
    try:
        a = np.broadcast_to(a, (n_envs, n_ch))
    except ValueError:
        raise ValueError(
            f"{name}: expected a scalar, shape ({n_ch},) or ({n_envs}, {n_ch}), got shape {np.shape(value)}"
        ) from None
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: values must be finite")
    return a


def _check_dt(dt: object) -> float:
    if isinstance(dt, bool) or not isinstance(dt, int | float | np.floating | np.integer):
        raise ValueError(f"dt: expected a number of seconds, got {dt!r}")
    dt = float(dt)
    if not (math.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt: must be a finite number > 0 s, got {dt!r}")
    return dt


def _rest_stim(n: int) -> np.ndarray:
    """The stimulation state at rest (kernel ``S_*`` rows): full synaptic resource, no block, nothing blanked."""
    stim = np.zeros((K.N_STIM, n))
    stim[K.S_SYN] = 1.0
    stim[K.S_LAST] = -math.inf
    return stim


def _pack_columns(params: BGParams, dt: float, dopamine: np.ndarray) -> np.ndarray:
    """(N_P, n_envs) kernel parameters, one column per environment's dopamine level."""
    cols = {}
    out = np.empty((K.N_P, dopamine.size))
    for e, d in enumerate(dopamine):
        key = float(d)
        if key not in cols:
            cols[key] = params.pack(dt, key)
        out[:, e] = cols[key]
    return out


def _relax(params: BGParams, dopamine: np.ndarray, cortex: np.ndarray,
           movement: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Equilibria (rates (N_NUC, n_ch, n), activations (N_NUC, n_ch, n)) for n (dopamine, cortex (n, n_ch),
    movement (n, n_ch) or None = 0) rows.

    Runs the kernel itself with every delay set to one step and no noise until nothing changes (the equilibria do not
    depend on the delays), so the equilibrium is that of exactly the integrated equations.
    """
    n, n_ch = cortex.shape
    p = _pack_columns(params, _RELAX_DT, dopamine)
    dly = np.ones(K.N_DELAYS, dtype=np.int64)
    L = 2
    b = np.array(
        [
            params.rate_D1_healthy,
            params.rate_D1_healthy,
            params.rate_STN_healthy,
            params.rate_GPe_healthy,
            params.rate_GPi_healthy,
            params.rate_Thal_healthy,
        ]
    )
    hist = np.broadcast_to(b[:, None, None, None], (K.N_NUC, L, n_ch, n)).copy()
    u = np.empty((K.N_NUC, n_ch, n))
    for i, x in enumerate(NUCLEI):
        m, bb = getattr(params, f"M_{x}"), getattr(params, f"B_{x}")
        u[i] = (np.log(b[i] / (m - b[i])) + math.log((m - bb) / bb)) * m / 4.0
    eta = np.zeros((n_ch, n))
    xi = np.zeros((1, n_ch, n))
    cx = np.ascontiguousarray(cortex.T[None, :, :])
    dbs = np.zeros((7, n))
    stim = _rest_stim(n)
    move = np.zeros((n_ch, n)) if movement is None else np.ascontiguousarray(movement.T)
    rec = np.zeros((1, K.N_REC, n_ch, n))
    gm = np.zeros((n_ch, n))
    step = 0
    chunk = 500
    prev = u.copy()
    for _ in range(200):  # up to 100 s of relaxation
        ok = K.advance(p, dly, hist, u, eta, xi, False, cx, move, dbs, stim, False, step, chunk, _RELAX_DT, rec, False,
                       gm, gm)  # fmt: skip
        step += chunk
        if not ok:
            raise BGDivergenceError("equilibrium search: the state became non-finite")
        if np.max(np.abs(u - prev)) <= 1e-12 * max(1.0, float(np.max(np.abs(u)))):
            rates = hist[:, step % L].copy()
            return rates, u.copy()
        prev[...] = u
    raise BGDivergenceError("equilibrium search: no steady state after 100 s of delay-free relaxation")


def equilibrium(params: BGParams, cortex: ArrayLike | None = None) -> dict[str, np.ndarray]:
    """The circuit's steady state for constant cortical rates (no noise, no stimulation).

    Args:
        params: the circuit (its ``dopamine`` level is used).
        cortex: per-channel cortical rate (spikes/s), scalar or shape (n_channels,); None = ``params.cortex_rate``.

    Returns:
        Rates (spikes/s) by population name, each of shape (n_channels,). The equilibrium exists whether or not it is
        stable; below the oscillation threshold of dopamine the circuit leaves it for a beta-band limit cycle.
    """
    n_ch = params.n_channels
    c = _row("cortex", params.cortex_rate if cortex is None else cortex, 1, n_ch)
    rates, _ = _relax(params, np.array([params.dopamine]), np.array(c))
    out = {x: rates[i, :, 0].copy() for i, x in enumerate(NUCLEI)}
    out["STN_out"] = out["STN"].copy()
    return out


@dataclass(frozen=True)
class LinearStability:
    """Linear stability of the STN–GPe loop around the equilibrium (HTB-style analytic condition).

    Around the equilibrium the loop's characteristic equation is (common mode of the channels; ``k`` are weights
    times the sigmoid slopes at the equilibrium, T = T_SG + T_GS)::

        (1 + τ_S s)(1 + τ_G s + k_GG e^(−s T_GG)) + K e^(−s T) = 0,   K = k_GS k_SG

    It has a root s = iω (a Hopf bifurcation: onset of a sustained oscillation at ω/2π) when K reaches
    K_crit = |(1 + iωτ_S)(1 + iωτ_G + k_GG e^(−iωT_GG))| at the ω where the left factor's phase plus ωT is π.
    The differential modes (channel differences) see the loop gain times (1 − stn_diffuse).

    Attributes:
        loop_gain: K of the common mode.
        critical_gain: K_crit.
        margin: K / K_crit (max over the modes); the equilibrium is stable below 1.
        frequency_hz: ω/2π at the crossing: the frequency of the oscillation born there.
    """

    loop_gain: float
    critical_gain: float
    margin: float
    frequency_hz: float


def _critical(kgg: float, tau_s: float, tau_g: float, t_loop: float, t_gg: float) -> tuple[float, float]:
    def phase(w: float) -> float:
        return math.atan(w * tau_s) + np.angle(1.0 + 1j * w * tau_g + kgg * np.exp(-1j * w * t_gg)) + w * t_loop

    lo, hi = 1e-3, 2.0 * math.pi * 1.0
    while phase(hi) < math.pi:
        hi *= 1.5
        if hi > 2.0 * math.pi * 1e4:
            raise ValueError("no phase crossover of the STN-GPe loop")
    w = brentq(lambda x: phase(x) - math.pi, lo, hi, xtol=1e-12)
    mag = abs((1.0 + 1j * w * tau_s) * (1.0 + 1j * w * tau_g + kgg * np.exp(-1j * w * t_gg)))
    return float(mag), w / (2.0 * math.pi)


def linear_stability(params: BGParams, cortex: ArrayLike | None = None) -> LinearStability:
    """Linearise the STN–GPe loop at the equilibrium of ``params`` (see :class:`LinearStability`)."""
    eq = equilibrium(params, cortex)
    eff = params.effective()
    s = float(np.mean(eq["STN"]))
    g = float(np.mean(eq["GPe"]))
    slope_s = 4.0 / params.M_STN * s * (1.0 - s / params.M_STN)
    slope_g = 4.0 / params.M_GPe * g * (1.0 - g / params.M_GPe)
    k_loop = eff["w_GS"] * slope_s * eff["w_SG"] * slope_g
    kgg = eff["w_GG"] * slope_g
    kc, f = _critical(kgg, params.tau_STN, params.tau_GPe, params.T_SG + params.T_GS, params.T_GG)
    return LinearStability(loop_gain=k_loop, critical_gain=kc, margin=k_loop / kc, frequency_hz=f)


# ----------------------------------------------------------------------------------------------------------------------
class BGCircuit:
    """A batch of basal-ganglia circuits advanced one control period at a time (for use inside an RL env).

    Each :meth:`step` integrates ``control_dt`` (20 ms by default) in steps of ``dt`` and returns the GPi rate
    averaged over that period, shape (n_envs, n_channels): the BG output that disinhibits (low) or suppresses (high)
    the MLR and thalamus. Environments share ``params`` except their dopamine level (:meth:`set_dopamine`).

    Args:
        params: circuit constants (its ``dopamine`` is every environment's initial level).
        n_envs: number of environments (≥ 1).
        dt: integration step (s); must divide ``control_dt`` and every delay of ``params``.
        control_dt: period of one :meth:`step` (s).
        seed: seed of the cortical fluctuation's generator (``numpy.random.default_rng``); see :meth:`reset`.
        noise_streams: ``"shared"`` (one generator for all environments: ``simulate_bg`` and the validation) or
            ``"per_env"`` (each environment its own SplitMix64 stream, seeded by :meth:`reset`'s ``noise_seeds``, so
            a batch equals its environments run one by one, as an RL vector env needs).
        band: (low, high) Hz of an online band-power tracker of the channel-mean STN somatic rate (e.g. the beta band
            (13, 30)); None = off. See :attr:`band_power`.
        band_tau: s, time constant of the tracker's moving average of the squared band-passed rate.
        blank_s: s, the band tracker's artefact blanking: for this long from each stimulation pulse the electrode
            sample is held at its last clean value (a whole number of ``dt``; 0 = none).

    Attributes:
        params: the circuit's constants.
        n_envs: number of environments.
        n_channels: action channels.
        dt: integration step (s).
        control_dt: period of one :meth:`step` (s).
        n_sub: integration steps per control period.
        step_index: integration steps since the last full :meth:`reset` (``time`` = step_index · dt, s).
    """

    def __init__(
        self,
        params: BGParams | None = None,
        n_envs: int = 1,
        dt: float = 0.0005,
        control_dt: float = _CONTROL_DT,
        seed: int | None = 0,
        noise_streams: str = "shared",
        band: tuple[float, float] | None = None,
        band_tau: float = 0.25,
        blank_s: float = 0.0,
    ) -> None:
        self.params = BGParams() if params is None else params
        if not isinstance(self.params, BGParams):
            raise TypeError(f"params: expected BGParams, got {type(self.params).__name__}")
        if isinstance(n_envs, bool) or not isinstance(n_envs, int | np.integer) or n_envs < 1:
            raise ValueError(f"n_envs: expected an integer >= 1, got {n_envs!r}")
        self.n_envs = int(n_envs)
        self.n_channels = self.params.n_channels
        self.dt = _check_dt(dt)
        control_dt = _check_dt(control_dt)
        n_sub = control_dt / self.dt
        if abs(n_sub - round(n_sub)) > 1e-6 * n_sub or round(n_sub) < 1:
            raise ValueError(f"dt: {self.dt!r} s does not divide control_dt = {control_dt!r} s into whole steps")
        self.control_dt = control_dt
        self.n_sub = round(n_sub)
        self._dly = self.params.delay_steps(self.dt)
        self._L = int(self._dly.max()) + 1
        n, c = self.n_envs, self.n_channels
        self._dopamine = np.full(n, self.params.dopamine)
        self._p = _pack_columns(self.params, self.dt, self._dopamine)
        self._hist = np.zeros((K.N_NUC, self._L, c, n))
        self._u = np.zeros((K.N_NUC, c, n))
        self._eta = np.zeros((c, n))
        self._xi = np.zeros((self.n_sub, c, n))
        self._cx = np.full((1, c, n), self.params.cortex_rate)
        self._default_cx = self._cx.copy()
        if noise_streams not in ("shared", "per_env"):
            raise ValueError(f"noise_streams: expected 'shared' or 'per_env', got {noise_streams!r}")
        self.noise_streams = noise_streams
        self._streams = np.zeros(n, dtype=np.uint64)  # per-env SplitMix64 states
        self._dbs = np.zeros((7, n))  # amplitude, frequency, origin step, phase, on, off, charge (_kernel.advance)
        self._dbs[5] = math.inf
        self._dbs[6] = 1.0
        self._stim = _rest_stim(n)
        self._move = np.zeros((c, n))
        self._use_dbs = False
        self._sense = np.zeros((self.n_sub, n))
        self._rec = np.zeros((1, K.N_REC, c, n))
        self._gpi = np.zeros((c, n))
        self._soma = np.zeros((c, n))
        self._seed = _check_seed("seed", seed)
        self.step_index = 0
        self._band = None
        if band is not None:
            from scipy.signal import butter

            lo, hi = (float(v) for v in band)
            if not (0.0 < lo < hi < 0.5 / self.dt) or not (math.isfinite(band_tau) and band_tau > 0.0):
                raise ValueError(f"band: expected 0 < low < high < {0.5 / self.dt:g} Hz and band_tau > 0, got "
                                 f"{band!r}, {band_tau!r}")  # fmt: skip
            self._band = np.ascontiguousarray(butter(2, (lo, hi), btype="bandpass", fs=1.0 / self.dt, output="sos"))
            self._band_zi = np.zeros((self._band.shape[0], 2, n))
            self._band_alpha = 1.0 - math.exp(-self.dt / band_tau)
            self._band_power = np.zeros(n)
            self._gpi_band_zi = np.zeros((self._band.shape[0], 2, c * n))
            self._gpi_band_power = np.zeros((c, n))
        blank = float(blank_s) / self.dt
        if not (math.isfinite(blank) and blank >= 0.0 and abs(blank - round(blank)) < 1e-6 and blank_s < control_dt):
            raise ValueError(f"blank_s: expected a whole number of dt = {self.dt:g} s in [0, control_dt), "
                             f"got {blank_s!r}")  # fmt: skip
        self._blank_steps = round(blank)
        self.reset(seed=seed)

    # ------------------------------------------------------------------------------------------------------------------
    @property
    def time(self) -> float:
        """Simulated time since the last :meth:`reset` (s)."""
        return self.step_index * self.dt

    @property
    def dopamine(self) -> np.ndarray:
        """Dopamine level of each environment (copy, shape (n_envs,))."""
        return self._dopamine.copy()

    def set_dopamine(self, dopamine: ArrayLike) -> None:
        """Change the dopamine level (scalar or per environment, each in [0, 1]); takes effect at the next step."""
        d = np.asarray(dopamine, dtype=np.float64)
        try:
            d = np.broadcast_to(d, (self.n_envs,)).copy()
        except ValueError:
            shape = np.shape(dopamine)
            raise ValueError(f"dopamine: expected a scalar or shape ({self.n_envs},), got {shape}") from None
        if not np.all((d >= 0.0) & (d <= 1.0)):
            raise ValueError("dopamine: every level must lie in [0, 1] (1 = healthy)")
        self._dopamine = d
        self._p = _pack_columns(self.params, self.dt, d)

    def set_dbs(self, dbs: DBS | None) -> None:
        """Set (or with None remove) the stimulation of every environment, from the current time on.

        The pulse clock starts at ``time + dbs.onset_s`` and the train stops ``dbs.offset_s`` after the current time
        (when given). The per-step ``dbs_amplitude`` of :meth:`step` overrides ``dbs.amplitude``.
        """
        if dbs is None:
            # let the synapses recover and the block decay in the kernel
            self._use_dbs = bool(np.any(self._stim[K.S_SYN] < 1.0) or np.any(self._stim[K.S_BLOCK] > 0.0))
            self._dbs[0] = 0.0
            return
        if not isinstance(dbs, DBS):
            raise TypeError(f"dbs: expected DBS or None, got {type(dbs).__name__}")
        self._dbs[0] = dbs.amplitude
        self._dbs[1] = dbs.frequency_hz
        self._dbs[2] = self.step_index  # the pulse clock's origin: now
        self._dbs[3] = dbs.onset_s
        self._dbs[4] = dbs.onset_s
        self._dbs[5] = dbs.end_s
        self._dbs[6] = dbs.charge
        self._stim[K.S_LAST] = -math.inf  # a new train: its first pulse at its onset
        self._use_dbs = True

    def set_movement(self, movement: ArrayLike) -> None:
        """Set the movement input of each channel (scalar, (n_ch,) or (n_envs, n_ch); 0 = at rest, 1 = moving),
        held from the next step until changed; it is not reset by :meth:`reset` (an input, like the cortex)."""
        self._move[...] = _row("movement", movement, self.n_envs, self.n_channels).T

    def reset(
        self,
        seed: int | None = None,
        cortex: ArrayLike | None = None,
        dopamine: ArrayLike | None = None,
        envs: ArrayLike | None = None,
        noise_seeds: ArrayLike | None = None,
    ) -> np.ndarray:
        """Start environments at their equilibrium, with constant history and no stimulation.

        Args:
            seed: reseeds the shared fluctuation generator (None keeps the constructor's seed sequence going); it is
                shared by all environments, so ``seed`` is only accepted when every environment is reset.
            noise_seeds: with ``noise_streams="per_env"``, one integer seed per reset environment (in ``envs``
                order); None = derived from the shared generator.
            cortex: the constant cortical rate whose equilibrium is the start (scalar, (n_ch,) or (n_envs, n_ch));
                None = ``params.cortex_rate``. It also becomes the cortex of steps given no cortex.
            dopamine: new dopamine levels (see :meth:`set_dopamine`); None keeps the current ones.
            envs: indices or boolean mask of the environments to reset (the others keep running, e.g. for an
                autoresetting vector env); None = all, which also sets the time to 0 and stops stimulation.

        Returns:
            The GPi rate at the start, shape (n_envs, n_channels) (all environments).
        """
        if envs is None:
            sel = np.arange(self.n_envs)
        else:
            sel = np.arange(self.n_envs)[np.asarray(envs)]
            if seed is not None:
                raise ValueError("seed: the fluctuation generator is shared; reseed only when resetting every env")
        if dopamine is not None:
            d = self._dopamine.copy()
            d[sel] = np.broadcast_to(np.asarray(dopamine, dtype=np.float64), (self.n_envs,))[sel]
            self.set_dopamine(d)
        _check_seed("seed", seed)
        if seed is not None or not hasattr(self, "_rng"):
            self._rng = np.random.default_rng(self._seed if seed is None else seed)
        if self.noise_streams == "per_env":
            if noise_seeds is None:
                seeds = self._rng.integers(0, 2**63, size=sel.size)
            else:
                seeds = np.asarray(noise_seeds).reshape(-1)
                if seeds.shape != (sel.size,) or not np.issubdtype(seeds.dtype, np.integer):
                    raise ValueError(f"noise_seeds: expected {sel.size} integers (one per reset env), got {seeds!r}")
            self._streams[sel] = seeds.astype(np.uint64)
        elif noise_seeds is not None:
            raise ValueError("noise_seeds: only with noise_streams='per_env'")
        c = self.params.cortex_rate if cortex is None else cortex
        cx = _row("cortex", c, self.n_envs, self.n_channels)
        self._default_cx[0][:, sel] = cx[sel].T
        # equilibria of the distinct (dopamine, cortex) rows, broadcast to the environments
        nc = self.n_channels
        keys = np.concatenate([self._dopamine[sel, None], cx[sel], self._move[:, sel].T], axis=1)
        uniq, inverse = np.unique(keys, axis=0, return_inverse=True)
        rates, u = _relax(self.params, uniq[:, 0], uniq[:, 1 : 1 + nc], uniq[:, 1 + nc :])
        inverse = np.asarray(inverse).reshape(-1)
        self._hist[..., sel] = rates[:, None, :, inverse]
        self._u[..., sel] = u[:, :, inverse]
        self._soma[:, sel] = rates[K.N_STN][:, inverse]
        self._eta[:, sel] = 0.0
        self._stim[:, sel] = _rest_stim(sel.size)
        self._dbs[0, sel] = 0.0
        if self._band is not None:
            self._band_zi[..., sel] = 0.0
            self._band_power[sel] = 0.0
            self._gpi_band_zi.reshape(self._band.shape[0], 2, self.n_channels, self.n_envs)[..., sel] = 0.0
            self._gpi_band_power[:, sel] = 0.0
        if envs is None:
            self._dbs[...] = 0.0
            self._dbs[5] = math.inf
            self._dbs[6] = 1.0
            self._use_dbs = False
            self.step_index = 0
        else:  # the reset environments' pulse clocks restart now (frequency and train limits kept)
            self._dbs[2, sel] = self.step_index
        return self._hist[K.N_GPI, self.step_index % self._L].T.copy()

    @property
    def rates(self) -> dict[str, np.ndarray]:
        """The current rates (spikes/s) by name (:data:`RATE_NAMES`), each of shape (n_envs, n_channels)."""
        cur = self.step_index % self._L
        out = {x: self._hist[i, cur].T.copy() for i, x in enumerate(NUCLEI)}
        out["STN_out"] = out["STN"]
        out["STN"] = self._soma.T.copy()
        return out

    @property
    def band_power(self) -> np.ndarray:
        """The online band power of the channel-mean STN somatic rate ((spikes/s)², shape (n_envs,)): the moving
        average of its squared band-passed value (``band``, ``band_tau`` of the constructor); 0 after a reset."""
        self._need_band("band_power")
        return self._band_power.copy()

    def step(
        self,
        cortex: ArrayLike | None = None,
        dbs_amplitude: ArrayLike | None = None,
        dbs_frequency: ArrayLike | None = None,
    ) -> np.ndarray:
        """Advance one control period.

        Args:
            cortex: cortical rate (spikes/s) of each channel held over the period: scalar, (n_channels,) or
                (n_envs, n_channels); None = the reset cortex. The OU fluctuation is added on top.
            dbs_amplitude: activated fraction of the STN per pulse, scalar or (n_envs,) in [0, 1]; it gates the
                pulse train set by :meth:`set_dbs` (130 Hz, 60 µs by default when none was set). None = keep.
            dbs_frequency: pulse frequency (Hz), scalar or (n_envs,) in [0, 1000]; None = keep. The pulse times
                follow each environment's last pulse by ``1 / frequency`` (a changed frequency takes effect from
                the last pulse; amplitude 0 delivers none).

        Returns:
            GPi rate averaged over the period (spikes/s), shape (n_envs, n_channels).

        Raises:
            BGDivergenceError: if the state became non-finite.
        """
        if cortex is None:
            cx = self._default_cx
        else:
            cx = self._cx
            cx[0] = _row("cortex", cortex, self.n_envs, self.n_channels).T
        if dbs_amplitude is not None:
            a = np.asarray(dbs_amplitude, dtype=np.float64)
            if a.ndim == 0:
                a = np.full(self.n_envs, float(a))
            if a.shape != (self.n_envs,) or not np.all((a >= 0.0) & (a <= 1.0)):
                raise ValueError(f"dbs_amplitude: expected a scalar or shape ({self.n_envs},) with values in [0, 1]")
            if not self._use_dbs:
                self.set_dbs(DBS(amplitude=0.0))
            self._dbs[0] = a
        if dbs_frequency is not None:
            f = np.broadcast_to(np.asarray(dbs_frequency, dtype=np.float64), (self.n_envs,))
            if not np.all((f >= 0.0) & (f <= 1000.0)):
                raise ValueError(f"dbs_frequency: expected a scalar or shape ({self.n_envs},) in [0, 1000] Hz")
            if not self._use_dbs:
                self.set_dbs(DBS(amplitude=0.0))
            self._dbs[1] = f
        return self._advance(cx)

    def advance_unchecked(self, cortex: np.ndarray, dbs_amplitude: np.ndarray | None = None,
                          dbs_frequency: np.ndarray | None = None) -> np.ndarray:  # fmt: skip
        """:meth:`step` without the argument checks, for a caller that guarantees them (an env's hot path):
        ``cortex`` (1, n_channels, n_envs) float64, ``dbs_amplitude`` / ``dbs_frequency`` (n_envs,) float64 in range
        or None. Returns the GPi rate averaged over the period, a view of shape (n_channels, n_envs) overwritten by
        the next step."""
        if dbs_amplitude is not None or dbs_frequency is not None:
            if not self._use_dbs:
                self.set_dbs(DBS(amplitude=0.0))
            if dbs_amplitude is not None:
                self._dbs[0] = dbs_amplitude
            if dbs_frequency is not None:
                self._dbs[1] = dbs_frequency
        self._advance(cortex)
        return self._gpi

    def _advance(self, cx: np.ndarray) -> np.ndarray:
        use_noise = self.params.noise_sd > 0.0
        if use_noise:
            if self.noise_streams == "per_env":
                K.fill_normals(self._streams, self._xi)
            else:
                self._rng.standard_normal(out=self._xi)
        if self._band is None:
            ok = K.advance(
                self._p, self._dly, self._hist, self._u, self._eta, self._xi, use_noise, cx, self._move, self._dbs,
                self._stim, self._use_dbs, self.step_index, self.n_sub, self.dt, self._rec, False, self._gpi,
                self._soma,
            )  # fmt: skip
        else:
            ok = K.advance(
                self._p, self._dly, self._hist, self._u, self._eta, self._xi, use_noise, cx, self._move, self._dbs,
                self._stim, self._use_dbs, self.step_index, self.n_sub, self.dt, self._rec, False, self._gpi,
                self._soma,
                self._band, self._band_zi, self._band_power, self._band_alpha, self._sense, self._blank_steps,
                self._gpi_band_zi, self._gpi_band_power,
            )  # fmt: skip
        self.step_index += self.n_sub
        if not ok:
            _raise_divergence(self._u, self._eta, self.time)
        return self._gpi.T.copy()

    def _need_band(self, name: str) -> None:
        if self._band is None:
            raise ValueError(f"{name}: the circuit was built without a band (BGCircuit(..., band=(low, high)))")

    @property
    def gpi_beta_power(self) -> np.ndarray:
        """The online band power of each channel's GPi rate ((spikes/s)², (n_envs, n_channels)), tracked like
        :attr:`band_power`: the beta pattern of the output that the MLR readout sees."""
        self._need_band("gpi_beta_power")
        return self._gpi_band_power.T.copy()

    @property
    def gpi_beta_view(self) -> np.ndarray:
        """:attr:`gpi_beta_power` as a read-only view (n_channels, n_envs) for hot paths."""
        self._need_band("gpi_beta_power")
        return _readonly(self._gpi_band_power)

    @property
    def sensed_view(self) -> np.ndarray:
        """The band-passed electrode samples of the last period (spikes/s, (n_sub, n_envs)), a read-only view
        overwritten by the next step (only with a ``band``)."""
        return _readonly(self._sense)

    @property
    def stn_rate(self) -> np.ndarray:
        """The channel-mean STN somatic rate now (spikes/s, shape (n_envs,))."""
        return self._soma.mean(axis=0)

    @property
    def stn_somatic(self) -> np.ndarray:
        """The STN somatic rate now, a read-only view (spikes/s, shape (n_channels, n_envs)) for hot paths."""
        return _readonly(self._soma)

    @property
    def band_power_view(self) -> np.ndarray:
        """:attr:`band_power` as a read-only view (updated in place by each step) for hot paths."""
        self._need_band("band_power")
        return _readonly(self._band_power)


def _readonly(a: np.ndarray) -> np.ndarray:
    """A read-only view of ``a`` (the hot-path accessors: the caller sees the state, cannot write it)."""
    v = a.view()
    v.flags.writeable = False
    return v


def _raise_divergence(u: np.ndarray, eta: np.ndarray, t: float) -> None:
    bad = ~np.isfinite(u)
    if np.any(bad):
        x, c, e = (int(v[0]) for v in np.nonzero(bad))
        raise BGDivergenceError(f"non-finite {NUCLEI[x]} activation in env {e}, channel {c}, by t = {t:.6g} s")
    raise BGDivergenceError(f"non-finite state (cortical fluctuation or GPi) by t = {t:.6g} s")


# ----------------------------------------------------------------------------------------------------------------------
def _check_seed(name: str, seed: object) -> int | None:
    """A generator seed: None or an integer >= 0 (numpy's rule), the argument named when it is not."""
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"{name}: expected None or an integer >= 0, got {seed!r}")
    return int(seed)


def _cortex_series(cortex: object, t: np.ndarray, n_ch: int, default: float) -> np.ndarray:
    """The cortical rate at the step times ``t`` (left points), shape (len(t), n_ch)."""
    n = t.size
    if cortex is None:
        return np.full((n, n_ch), default)
    if callable(cortex):
        out = np.empty((n, n_ch))
        for k, tk in enumerate(t):
            try:
                out[k] = np.broadcast_to(np.asarray(cortex(float(tk)), dtype=np.float64), (n_ch,))
            except (TypeError, ValueError):
                raise ValueError(f"cortex: the callable must return a scalar or shape ({n_ch},)") from None
    else:
        try:
            a = np.asarray(cortex, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"cortex: expected None, a callable or numbers (spikes/s), got {cortex!r}") from None
        if a.ndim == 0 or a.shape == (n_ch,):
            out = np.broadcast_to(a, (n, n_ch)).copy()
        elif a.shape in ((n + 1, n_ch), (n + 1,)):
            out = (a if a.ndim == 2 else a[:, None] * np.ones(n_ch))[:n].copy()
        else:
            raise ValueError(
                f"cortex: expected None, a callable, a scalar, shape ({n_ch},), ({n + 1},) or ({n + 1}, {n_ch}) "
                f"(one row per sample time), got shape {a.shape}"
            )
    if not np.all(np.isfinite(out)):
        raise ValueError("cortex: values must be finite")
    if np.any(out < 0.0) or np.any(out > MAX_RATE):
        raise ValueError(f"cortex: rates must lie in [0, {MAX_RATE:g}] spikes/s, got values in "
                         f"[{out.min():g}, {out.max():g}]")  # fmt: skip
    return out


def simulate_bg(
    params: BGParams,
    t_end: float,
    dt: float,
    cortex: ArrayLike | Callable[[float], ArrayLike] | None = None,
    dbs: DBS | None = None,
    *,
    seed: int | None = 0,
    movement: ArrayLike | None = None,
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Simulate one basal-ganglia circuit from its equilibrium.

    Args:
        params: circuit constants, including the ``dopamine`` level.
        t_end: duration (s), > 0; rounded to a whole number of steps.
        dt: integration step (s), > 0; every delay of ``params`` must be a whole number (≥ 1) of steps.
            0.5 ms is the default of :class:`BGCircuit`; 1 ms also works with the default delays.
        cortex: the per-channel cortical rate (spikes/s), before the OU fluctuation: None = tonic
            ``params.cortex_rate``; a scalar or (n_channels,) array = constant; an array of shape (len(t),) or
            (len(t), n_channels) = one row per sample time t (row k holds over [t_k, t_k + dt); the last row is
            unused); or a callable ``f(t) -> scalar | (n_channels,)`` called at every step's start time. The start is
            the equilibrium for the first value.
        dbs: a :class:`DBS` pulse train to the STN, or None.
        seed: seed of the cortical fluctuation (``numpy.random.default_rng``); the same seed gives the same run.
        movement: the movement input of each channel, held over the run (scalar or (n_channels,); 0 = at rest,
            None = 0); the start is the equilibrium with it.

    Returns:
        ``(t, rates)``: ``t`` of shape (n + 1,) from 0 to n·dt, and ``rates`` mapping every name of
        :data:`RATE_NAMES` (``"D1", "D2", "STN", "GPe", "GPi", "Thal", "STN_out"``) to an array of shape
        (n + 1, n_channels) in spikes/s; row 0 is the equilibrium.

    Raises:
        ValueError: on a bad ``t_end``, ``dt`` (not dividing a delay), ``cortex`` shape or non-finite input.
        BGDivergenceError: if the state became non-finite.
    """
    if not isinstance(params, BGParams):
        raise TypeError(f"params: expected BGParams, got {type(params).__name__}")
    dt = _check_dt(dt)
    _check_seed("seed", seed)
    if isinstance(t_end, bool) or not isinstance(t_end, int | float | np.floating | np.integer):
        raise ValueError(f"t_end: expected a number of seconds, got {t_end!r}")
    t_end = float(t_end)
    n = round(t_end / dt) if math.isfinite(t_end) else 0
    if not (math.isfinite(t_end) and t_end > 0.0 and n >= 1):
        raise ValueError(f"t_end: must be a finite duration of at least one step dt = {dt!r} s, got {t_end!r}")
    if dbs is not None and not isinstance(dbs, DBS):
        raise TypeError(f"dbs: expected DBS or None, got {type(dbs).__name__}")
    n_ch = params.n_channels
    check_recording("simulate_bg", f"t_end = {t_end:g} s at dt = {dt:g} s", n + 1, 8 * (1 + 3 * K.N_REC * n_ch + n_ch),
                    "shorten t_end or raise dt")
    t = np.arange(n + 1) * dt
    cx_all = _cortex_series(cortex, t[:-1], n_ch, params.cortex_rate)
    circ = BGCircuit(params, n_envs=1, dt=dt, control_dt=dt, seed=seed)
    if movement is not None:
        circ.set_movement(movement)
    circ.reset(seed=seed, cortex=cx_all[0])
    if dbs is not None:
        circ.set_dbs(dbs)
    out = np.empty((n + 1, K.N_REC, n_ch))
    r0 = circ.rates
    for i, x in enumerate(NUCLEI):
        out[0, i] = r0["STN_out" if x == "STN" else x][0]
    out[0, K.R_STN_SOMA] = r0["STN"][0]
    use_noise = params.noise_sd > 0.0
    chunk = 20000
    k0 = 0
    while k0 < n:
        m = min(chunk, n - k0)
        xi = np.empty((m, n_ch, 1))
        if use_noise:
            circ._rng.standard_normal(out=xi)
        cx = np.ascontiguousarray(cx_all[k0 : k0 + m, :, None])
        rec = np.empty((m, K.N_REC, n_ch, 1))
        gm = np.empty((n_ch, 1))
        ok = K.advance(
            circ._p, circ._dly, circ._hist, circ._u, circ._eta, xi, use_noise, cx, circ._move, circ._dbs,
            circ._stim, circ._use_dbs, k0, m, dt, rec, True, gm, circ._soma,
        )  # fmt: skip
        if not ok:
            _raise_divergence(circ._u, circ._eta, (k0 + m) * dt)
        out[k0 + 1 : k0 + 1 + m] = rec[:, :, :, 0]
        k0 += m
    rates = {x: out[:, i] for i, x in enumerate(NUCLEI)}
    rates["STN_out"] = rates["STN"]
    rates["STN"] = out[:, K.R_STN_SOMA]
    return t, rates
