"""The compiled integrator of the basal-ganglia circuit (one implementation for :func:`simulate_bg` and the stepper).

Layout: every array has the environment (lane) axis last, so that the innermost loop runs over environments and
LLVM vectorises it (``vlogistic`` is branch-free, see :mod:`nms_gym._vmath`).

* ``p``      (N_P, n_envs) float64 — packed effective parameters, index constants ``P_*`` (see :mod:`.params`);
* ``dly``    (N_DELAYS,) int64 — delays in integration steps, index constants ``D_*``;
* ``hist``   (N_NUC, L, n_ch, n_envs) float64 — ring buffer of the *rates* (spikes/s) of the six nuclei; slot
  ``n % L`` holds the rates at step n;
* ``u``      (N_NUC, n_ch, n_envs) float64 — the activation (input-current) state of each population;
* ``eta``    (n_ch, n_envs) float64 — the Ornstein–Uhlenbeck cortical fluctuation (spikes/s);
* ``xi``     (n_sub, n_ch, n_envs) float64 — standard normal draws for the fluctuation (unused when its sd is 0);
* ``cortex`` (n_cx, n_ch, n_envs) float64 — mean cortical rate (spikes/s); ``n_cx`` is 1 (held over the call)
  or ``n_sub`` (one row per step);
* ``move``   (n_ch, n_envs) float64 — the movement input of each channel (0 at rest, 1 moving), onto D2;
* ``dbs``    (7, n_envs) float64 — ``[amplitude, frequency_hz, origin_step, phase_s, on_s, off_s, charge]`` per
  environment: the first pulse at ``phase_s`` on the environment's clock, each next one ``1 / frequency_hz`` after
  the last (a changed frequency takes effect from the last pulse, as a stimulator's), counted while
  ``on_s <= t < off_s`` and the amplitude is > 0; ``charge`` is the charge per pulse relative to a 60-µs pulse;
* ``stim``   (N_STIM, n_envs) float64 — the stimulation state: the locked axons' synaptic resource x (1 at rest),
  the block drive z (0 at rest), the electrode's sample-and-hold (held value, blanking steps left) and the last
  pulse's time;
* ``gpi_mean``, ``soma`` (n_ch, n_envs) float64 — outputs: GPi averaged over the call, STN somatic rate at its end.

Each step (exponential Euler with the delayed inputs averaged over the step):

    u ← I + (u − I) e^(−dt/τ),     I = Σ_j w_j · ½ (r_j(t_n − T_j) + r_j(t_n + dt − T_j)) + drives

which is exact for the linear leak, second-order for the delayed terms (their mean over the step), and needs every
delay to be a whole number (≥ 1) of steps. The rates are ``r = M / (1 + ((M − B)/B) e^(−4u/M))``.

Stimulation works through its pulses. Each pulse adds its charge to the block drive z, which decays with
τ_block; the stimulus-locked fraction of the STN output is ``amplitude · b``, ``b = h / (1 + h)``,
``h = (z / z_half)^n``. The STN's efferent rate (what the ring buffer stores and GPe/GPi read) is
``(1 − amplitude·b) r_soma + amplitude·b · Σ_k x_k δ(t − t_k)``: the volleys, each carrying the available resource
x_k (which then loses the fraction U and recovers with τ_rec), are deposited in the step that contains the pulse.
Below the block frequency (b ≈ 0) pulses leave the output as it is, whatever the amplitude.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from nms_gym._vmath import vlogistic

# ----------------------------------------------------------------------------------------------------------------------
# Nuclei (first axis of hist, u and of the recorded rates)
N_D1 = 0
N_D2 = 1
N_STN = 2
N_GPE = 3
N_GPI = 4
N_THAL = 5
N_NUC = 6
NUCLEI = ("D1", "D2", "STN", "GPe", "GPi", "Thal")

# Delays (index into dly), in steps
D_SG = 0  # STN -> GPe
D_GS = 1  # GPe -> STN
D_GG = 2  # GPe -> GPe
D_D2G = 3  # D2 -> GPe
D_D1GI = 4  # D1 -> GPi
D_SGI = 5  # STN -> GPi
D_GGI = 6  # GPe -> GPi
D_GIT = 7  # GPi -> Thal
N_DELAYS = 8

# Packed effective parameters (rows of p). Sigmoid r = M * logistic(a u - b), a = 4/M, b = ln((M - B)/B).
P_DECAY = 0  # 6 rows: exp(-dt/tau_X) for X in NUCLEI order
P_M = 6  # 6 rows: M_X (spikes/s)
P_A = 12  # 6 rows: 4/M_X
P_B = 18  # 6 rows: ln((M_X - B_X)/B_X)
P_BIAS = 24  # 6 rows: tonic input I0_X
P_W_CD1 = 30  # cortex -> D1, already times (1 + lambda)
P_W_CD2 = 31  # cortex -> D2, already times (1 - lambda)
P_W_CS = 32
P_W_GS = 33
P_W_SG = 34
P_W_GG = 35
P_W_D2G = 36
P_W_D1GI = 37
P_W_SGI = 38
P_W_GGI = 39
P_W_CT = 40
P_W_GIT = 41
P_DIFFUSE = 42  # fraction of the STN output that is diffuse (channel mean)
P_ETA_DECAY = 43  # exp(-dt/tau_noise)
P_ETA_KICK = 44  # noise_sd * sqrt(1 - decay^2)
P_SYN_U = 45  # fraction of the efferent synaptic resource used by one pulse-evoked volley
P_SYN_DECAY = 46  # exp(-dt/tau_rec) of the resource's recovery
P_BLK_DECAY = 47  # exp(-dt/tau_block) of the pulse-accumulated block drive z
P_BLK_HALF = 48  # z at which half of the activated STN output is blocked
P_BLK_HILL = 49  # Hill exponent of the block
P_W_MOVE_D2 = 50  # weight of the movement input onto the D2 population
N_P = 51

# Rows of the stimulation state ``stim`` (4, n_envs)
S_SYN = 0  # available fraction of the activated axons' synaptic resource (1 at rest)
S_BLOCK = 1  # pulse-accumulated block drive z (charge units; 0 at rest)
S_HELD = 2  # the sensed electrode sample held through a blanking window
S_BLANK = 3  # blanking steps left
S_LAST = 4  # time of the last pulse on the environment's clock (s; -inf before the first)
N_STIM = 5

# Rows of the recorded rates: the six nuclei (the STN row is the efferent rate, what GPe and GPi receive),
# then the STN somatic rate.
R_STN_SOMA = 6
N_REC = 7


_NO_BAND = np.zeros((0, 6))
_NO_BAND_ZI = np.zeros((0, 2, 1))
_NO_POWER = np.zeros(1)
_NO_SENSE = np.zeros((1, 1))


@nb.njit(cache=True, inline="always")
def _rate(u: float, m: float, a: float, b: float) -> float:
    return m * vlogistic(a * u - b)


@nb.njit(cache=True, inline="always")
def _inc(s: int, n: int) -> int:
    """The ring slot after ``s`` in a buffer of ``n`` slots."""
    s += 1
    return 0 if s == n else s


@nb.njit(cache=True, inline="always")
def _pulses_in(stim: np.ndarray, e: int, t0: float, dt: float, freq: float, phase: float, on: float,
               off: float) -> int:  # fmt: skip
    """Number of pulses in [t0, t0 + dt) ∩ [on, off): the next pulse comes 1 / freq after the last one (a changed
    frequency takes effect from the last pulse, as a stimulator's; the first pulse at ``phase``; after a pause, at
    once); the last pulse's time is kept in ``stim[S_LAST, e]``."""
    if freq <= 0.0:
        return 0
    last = stim[S_LAST, e]
    nxt = max(phase, t0) if last == -math.inf else max(last + 1.0 / freq, t0)
    hi = min(t0 + dt, off)
    count = 0
    while nxt < hi:
        if nxt >= on:
            count += 1
            last = nxt
        nxt += 1.0 / freq
    stim[S_LAST, e] = last
    return count


@nb.njit(cache=True, inline="always")
def _stimulate(p: np.ndarray, dbs: np.ndarray, stim: np.ndarray, e: int, n: int, dt: float,
               blank_steps: int) -> tuple[float, float]:  # fmt: skip
    """One step of environment ``e``'s stimulation from absolute step ``n``: the locked axons' synapses recover and
    the block drive decays, then each pulse in the step transmits the available resource (and uses the fraction U of
    it), adds its charge to the block drive and opens the electrode's blanking window. Returns the pulse-evoked
    volley rate over the step (spikes/s) and the stimulus-locked fraction of the STN output."""
    t0 = (n - dbs[2, e]) * dt  # since the environment's pulse-clock origin
    x = 1.0 - (1.0 - stim[S_SYN, e]) * p[P_SYN_DECAY, e]
    z = stim[S_BLOCK, e] * p[P_BLK_DECAY, e]
    drive = 0.0
    if dbs[0, e] > 0.0:
        pulses = _pulses_in(stim, e, t0, dt, dbs[1, e], dbs[3, e], dbs[4, e], dbs[5, e])
        for _ in range(pulses):
            drive += x
            x -= p[P_SYN_U, e] * x
        z += pulses * dbs[6, e]
        if pulses > 0:
            stim[S_BLANK, e] = blank_steps
    stim[S_SYN, e] = x
    stim[S_BLOCK, e] = z
    h = (z / p[P_BLK_HALF, e]) ** p[P_BLK_HILL, e]
    return drive / dt, dbs[0, e] * h / (1.0 + h)


@nb.njit(cache=True, inline="always")
def _electrode_sample(stim: np.ndarray, e: int, v: float) -> float:
    """The electrode's sample of the STN signal ``v``: held at its last clean value inside a blanking window (the
    stimulation artefact's), which it counts down."""
    if stim[S_BLANK, e] > 0.0:
        stim[S_BLANK, e] -= 1.0
        return stim[S_HELD, e]
    stim[S_HELD, e] = v
    return v


@nb.njit(cache=True, inline="always")
def _stn_channel_means(hist: np.ndarray, s0: np.ndarray, s1: np.ndarray, sbar_g: np.ndarray,
                       sbar_i: np.ndarray) -> None:
    """Each env's channel mean of the step-averaged delayed STN rate as GPe (``sbar_g``) and GPi (``sbar_i``) see it
    (the diffuse share of the STN's projection)."""
    n_ch, n_envs = hist.shape[2], hist.shape[3]
    inv2n = 0.5 / n_ch
    for e in range(n_envs):
        sbar_g[e] = 0.0
        sbar_i[e] = 0.0
    for c in range(n_ch):
        for e in range(n_envs):
            sbar_g[e] += hist[N_STN, s0[D_SG], c, e] + hist[N_STN, s1[D_SG], c, e]
            sbar_i[e] += hist[N_STN, s0[D_SGI], c, e] + hist[N_STN, s1[D_SGI], c, e]
    for e in range(n_envs):
        sbar_g[e] *= inv2n
        sbar_i[e] *= inv2n


@nb.njit(cache=True, inline="always")
def _membranes(p: np.ndarray, hist: np.ndarray, u: np.ndarray, cx: float, mv: float, c: int, e: int, s0: np.ndarray,
               s1: np.ndarray, sbar_g: float, sbar_i: float) -> None:
    """One step of the six membrane inputs of channel ``c`` of env ``e`` (exponential integration towards each
    nucleus's input): ``cx`` the cortical drive with its noise, ``mv`` the movement input, the delayed rates read from
    ``hist`` at the slots ``s0`` / ``s1`` (their two samples' mean over the step), ``sbar_g`` / ``sbar_i`` the channel
    mean of the STN rate seen by GPe / GPi (the diffuse share ``P_DIFFUSE``)."""
    kap = p[P_DIFFUSE, e]
    s_g = (1.0 - kap) * 0.5 * (hist[N_STN, s0[D_SG], c, e] + hist[N_STN, s1[D_SG], c, e]) + kap * sbar_g
    s_i = (1.0 - kap) * 0.5 * (hist[N_STN, s0[D_SGI], c, e] + hist[N_STN, s1[D_SGI], c, e]) + kap * sbar_i
    g_s = 0.5 * (hist[N_GPE, s0[D_GS], c, e] + hist[N_GPE, s1[D_GS], c, e])
    g_g = 0.5 * (hist[N_GPE, s0[D_GG], c, e] + hist[N_GPE, s1[D_GG], c, e])
    g_i = 0.5 * (hist[N_GPE, s0[D_GGI], c, e] + hist[N_GPE, s1[D_GGI], c, e])
    d2 = 0.5 * (hist[N_D2, s0[D_D2G], c, e] + hist[N_D2, s1[D_D2G], c, e])
    d1 = 0.5 * (hist[N_D1, s0[D_D1GI], c, e] + hist[N_D1, s1[D_D1GI], c, e])
    gi = 0.5 * (hist[N_GPI, s0[D_GIT], c, e] + hist[N_GPI, s1[D_GIT], c, e])
    inp_d1 = p[P_W_CD1, e] * cx + p[P_BIAS + N_D1, e]
    inp_d2 = p[P_W_CD2, e] * cx + p[P_BIAS + N_D2, e] + p[P_W_MOVE_D2, e] * mv
    inp_s = p[P_W_CS, e] * cx - p[P_W_GS, e] * g_s + p[P_BIAS + N_STN, e]
    inp_g = p[P_W_SG, e] * s_g - p[P_W_GG, e] * g_g - p[P_W_D2G, e] * d2 + p[P_BIAS + N_GPE, e]
    inp_i = p[P_W_SGI, e] * s_i - p[P_W_GGI, e] * g_i - p[P_W_D1GI, e] * d1 + p[P_BIAS + N_GPI, e]
    inp_t = p[P_W_CT, e] * cx - p[P_W_GIT, e] * gi + p[P_BIAS + N_THAL, e]
    u[N_D1, c, e] = inp_d1 + (u[N_D1, c, e] - inp_d1) * p[P_DECAY + N_D1, e]
    u[N_D2, c, e] = inp_d2 + (u[N_D2, c, e] - inp_d2) * p[P_DECAY + N_D2, e]
    u[N_STN, c, e] = inp_s + (u[N_STN, c, e] - inp_s) * p[P_DECAY + N_STN, e]
    u[N_GPE, c, e] = inp_g + (u[N_GPE, c, e] - inp_g) * p[P_DECAY + N_GPE, e]
    u[N_GPI, c, e] = inp_i + (u[N_GPI, c, e] - inp_i) * p[P_DECAY + N_GPI, e]
    u[N_THAL, c, e] = inp_t + (u[N_THAL, c, e] - inp_t) * p[P_DECAY + N_THAL, e]


@nb.njit(cache=True, inline="always")
def _sense(band: np.ndarray, band_zi: np.ndarray, band_power: np.ndarray, band_alpha: float, gpi_band_zi: np.ndarray,
           gpi_band_power: np.ndarray, stim: np.ndarray, hist: np.ndarray, soma: np.ndarray, sense: np.ndarray, k: int,
           nxt: int) -> None:
    """Step ``k``'s sensing: each env's electrode sample (the channel-mean STN somatic rate, blanked) band-passed into
    ``sense[k]`` and its moving power; each channel's GPi rate band-passed into its moving power."""
    n_ch, n_envs = soma.shape
    for e in range(n_envs):
        v = 0.0
        for c in range(n_ch):
            v += soma[c, e]
        y = _band_step(band, band_zi, e, _electrode_sample(stim, e, v / n_ch))
        sense[k, e] = y
        band_power[e] += band_alpha * (y * y - band_power[e])
    for c in range(n_ch):
        for e in range(n_envs):
            y = _band_step(band, gpi_band_zi, c * n_envs + e, hist[N_GPI, nxt, c, e])
            gpi_band_power[c, e] += band_alpha * (y * y - gpi_band_power[c, e])


@nb.njit(cache=True, inline="always")
def _finished(u: np.ndarray, eta: np.ndarray, soma: np.ndarray, stim: np.ndarray, gpi_mean: np.ndarray,
              n_sub: int) -> bool:
    """The GPi sums of the call into its mean; whether every state is finite."""
    n_ch, n_envs = gpi_mean.shape
    inv = 1.0 / n_sub
    ok = True
    for c in range(n_ch):
        for e in range(n_envs):
            gpi_mean[c, e] *= inv
            v = gpi_mean[c, e] + eta[c, e] + soma[c, e] + stim[S_BLOCK, e]
            for x in range(N_NUC):
                v += u[x, c, e]
            if not (abs(v) < 1e300):
                ok = False
    return ok


@nb.njit(cache=True)
def advance(
    p: np.ndarray,
    dly: np.ndarray,
    hist: np.ndarray,
    u: np.ndarray,
    eta: np.ndarray,
    xi: np.ndarray,
    use_noise: bool,
    cortex: np.ndarray,
    move: np.ndarray,
    dbs: np.ndarray,
    stim: np.ndarray,
    use_dbs: bool,
    step0: int,
    n_sub: int,
    dt: float,
    rec: np.ndarray,
    record: bool,
    gpi_mean: np.ndarray,
    soma: np.ndarray,
    band: np.ndarray = _NO_BAND,
    band_zi: np.ndarray = _NO_BAND_ZI,
    band_power: np.ndarray = _NO_POWER,
    band_alpha: float = 0.0,
    sense: np.ndarray = _NO_SENSE,
    blank_steps: int = 0,
    gpi_band_zi: np.ndarray = _NO_BAND_ZI,
    gpi_band_power: np.ndarray = _NO_SENSE,
) -> bool:
    """Advance every environment by ``n_sub`` steps from absolute step ``step0``; return False on a non-finite state.

    ``move`` (n_ch, n_envs) is the movement input of each channel (1, held over the call; it drives D2 with weight
    ``P_W_MOVE_D2``).
    ``dbs`` (7, n_envs) holds ``[amplitude, frequency_hz, origin_step, phase_s, on_s, off_s, charge]``: each
    environment's pulse clock counts from its own origin (an absolute step index, so the time since it,
    ``(n − origin) · dt``, is the same floating-point number whenever the environment started); ``charge`` is the
    charge per pulse relative to a 60-µs pulse. ``stim`` (N_STIM, n_envs) is the stimulation state (rows ``S_*``).
    ``rec`` (n_sub, N_REC, n_ch, n_envs) receives the rates after each step when ``record``; ``gpi_mean``
    (n_ch, n_envs) receives the GPi rate averaged over the new steps and ``soma`` (n_ch, n_envs) the STN somatic rate
    at the end. With a band-pass filter ``band`` (S, 6) second-order sections (S > 0; states ``band_zi``
    (S, 2, n_envs)) each step's electrode sample (the channel-mean STN somatic rate, held through ``blank_steps``
    steps from each pulse: artefact blanking) is filtered into ``sense`` (n_sub, n_envs), and ``band_power``
    (n_envs,) tracks the moving average (factor ``band_alpha`` per step) of its square; ``gpi_band_power``
    (n_ch, n_envs) does the same for each channel's GPi rate (filter states ``gpi_band_zi`` (S, 2, n_ch · n_envs)),
    the beta pattern that the MLR readout sees.
    """
    _, L, n_ch, n_envs = hist.shape
    per_step_cortex = cortex.shape[0] > 1
    sbar_g = np.empty(n_envs)  # channel mean of the step-averaged delayed STN rate seen by GPe
    sbar_i = np.empty(n_envs)  # ... and by GPi
    frac = np.zeros(n_envs)  # stimulus-locked fraction of the STN output (amplitude x block)
    volley = np.zeros(n_envs)  # pulse-evoked efferent rate over this step (spikes/s)
    for c in range(n_ch):
        for e in range(n_envs):
            gpi_mean[c, e] = 0.0
    # ring-buffer slots: the current step (cur), the next (nxt), and for every delay D_* the samples n - d (s0) and
    # n + 1 - d (s1); all advance by one slot per step (wrapping at L) instead of a modulo per read
    cur = step0 % L
    nxt = _inc(cur, L)
    s0 = np.empty(N_DELAYS, dtype=np.int64)
    s1 = np.empty(N_DELAYS, dtype=np.int64)
    for d in range(N_DELAYS):
        s0[d] = (cur - dly[d] + L) % L
    for k in range(n_sub):
        n = step0 + k
        kc = k if per_step_cortex else 0
        for d in range(N_DELAYS):
            s1[d] = _inc(s0[d], L)
        _stn_channel_means(hist, s0, s1, sbar_g, sbar_i)
        if use_dbs:
            for e in range(n_envs):
                volley[e], frac[e] = _stimulate(p, dbs, stim, e, n, dt, blank_steps)
        for c in range(n_ch):
            for e in range(n_envs):
                _membranes(p, hist, u, cortex[kc, c, e] + eta[c, e], move[c, e], c, e, s0, s1, sbar_g[e], sbar_i[e])
            for x in range(N_NUC):
                for e in range(n_envs):
                    hist[x, nxt, c, e] = _rate(u[x, c, e], p[P_M + x, e], p[P_A + x, e], p[P_B + x, e])
            for e in range(n_envs):
                soma[c, e] = hist[N_STN, nxt, c, e]
            if record:
                for e in range(n_envs):
                    rec[k, R_STN_SOMA, c, e] = hist[N_STN, nxt, c, e]
            if use_dbs:
                for e in range(n_envs):
                    hist[N_STN, nxt, c, e] = (1.0 - frac[e]) * hist[N_STN, nxt, c, e] + frac[e] * volley[e]
            for e in range(n_envs):
                gpi_mean[c, e] += hist[N_GPI, nxt, c, e]
        if band.shape[0] > 0:
            _sense(band, band_zi, band_power, band_alpha, gpi_band_zi, gpi_band_power, stim, hist, soma, sense, k,
                   nxt)  # fmt: skip
        if use_noise:
            for c in range(n_ch):
                for e in range(n_envs):
                    eta[c, e] = eta[c, e] * p[P_ETA_DECAY, e] + p[P_ETA_KICK, e] * xi[k, c, e]
        if record:
            for x in range(N_NUC):
                for c in range(n_ch):
                    for e in range(n_envs):
                        rec[k, x, c, e] = hist[x, nxt, c, e]
        nxt = _inc(nxt, L)
        for d in range(N_DELAYS):
            s0[d] = s1[d]
    return _finished(u, eta, soma, stim, gpi_mean, n_sub)


# ---- per-environment noise streams -------------------------------------------------------------------------------
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_TO_UNIT = 1.0 / 9007199254740992.0  # 2^-53


@nb.njit(cache=True, inline="always")
def _splitmix64(s: np.uint64) -> tuple[np.uint64, np.uint64]:
    """SplitMix64 (Steele, Lea & Flood 2014): the next state and a 64-bit output."""
    s = s + _GOLDEN
    z = s
    z = (z ^ (z >> np.uint64(30))) * _MIX1
    z = (z ^ (z >> np.uint64(27))) * _MIX2
    return s, z ^ (z >> np.uint64(31))


@nb.njit(cache=True)
def fill_normals(state: np.ndarray, xi: np.ndarray) -> None:
    """Fill ``xi`` (n_sub, n_ch, n_envs) with standard normals, each environment from its own SplitMix64 stream
    ``state[e]`` (advanced in place; Box–Muller on uniforms in (0, 1]): an environment's noise depends only on its own
    seed, so a batch equals its environments run one by one."""
    n_sub, n_ch, n_envs = xi.shape
    for e in range(n_envs):
        s = state[e]
        for k in range(n_sub):
            for c in range(0, n_ch, 2):
                s, a = _splitmix64(s)
                s, b = _splitmix64(s)
                u1 = (np.float64(a >> np.uint64(11)) + 1.0) * _TO_UNIT
                u2 = np.float64(b >> np.uint64(11)) * _TO_UNIT
                r = math.sqrt(-2.0 * math.log(u1))
                xi[k, c, e] = r * math.cos(2.0 * math.pi * u2)
                if c + 1 < n_ch:
                    xi[k, c + 1, e] = r * math.sin(2.0 * math.pi * u2)
        state[e] = s


# ---- online band power -------------------------------------------------------------------------------------------
@nb.njit(cache=True, inline="always")
def _band_step(sos: np.ndarray, zi: np.ndarray, e: int, x: float) -> float:
    """One sample ``x`` of environment ``e`` through the second-order sections ``sos`` (direct form II transposed,
    states ``zi[:, :, e]``); returns the filtered sample."""
    v = x
    for j in range(sos.shape[0]):
        y = sos[j, 0] * v + zi[j, 0, e]
        zi[j, 0, e] = sos[j, 1] * v - sos[j, 4] * y + zi[j, 1, e]
        zi[j, 1, e] = sos[j, 2] * v - sos[j, 5] * y
        v = y
    return v
