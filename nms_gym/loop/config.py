"""Closed-loop configuration: which CPG drives which muscles and reads which joint, as data.

A loop is a held-trunk (or free) gait2de body plus a table of CPGs. Each CPG entry names the joint its sensory
neurons read, the muscles its flexor and extensor motoneurons excite, its Rowat–Selverston / layer parameters
(any :class:`~nms_gym.neural.CPGParams` field) and optional per-side motoneuron and sensory-neuron settings
(the flexor and extensor motoneurons of a joint may differ, e.g. because Iliopsoas is weaker than Glutei).
A new network is a new file of this form (see the README's \"How to add a network of CPGs\").
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Literal

from .._config import ConfigError, from_mapping, read_toml
from ..body import layout
from ..body.aid import AidParams
from ..neural import CPGParams

HIST_LEN = 256
"""Substeps of sensory history the loop keeps per CPG (the joint-angle and foot-load delay lines: 0.256 s at 1 ms)."""


@dataclass(frozen=True)
class SideParams:
    """Per-side overrides of the motoneuron and sensory-neuron parameters (``None`` = the CPG's value)."""

    mn_alpha: float | None = None  # 1, MN sigmoid slope
    mn_theta: float | None = None  # 1, MN threshold
    w_pf_mn: float | None = None  # 1, PF -> MN weight
    w_sn_mn: float | None = None  # 1, SN -> MN weight (negative = inhibitory reflex)
    sn_alpha: float | None = None  # rad^-1, this side's sensory slope
    sn_theta: float | None = None  # rad, this side's sensory threshold (the soft joint limit)
    pf_theta: float | None = None  # V units, this side's PF threshold
    theta_mlr_gain: float | None = None  # 1, how theta_MLR moves this side's PF threshold (see CPGParams)


@dataclass(frozen=True)
class LoadSensor:
    """A CPG's foot-load sensor: the vertical ground reaction of one foot, in body weights (0 in the air, about 1
    in single support), fed to the CPG's motoneurons and rhythm generator.

    The input L enters the motoneuron drive beside the articular SN (eq. 6 with a second sensory input, kept on the
    author's /2 divisor so that a network without load sensors is unchanged)::

        MN_X = σ(α_MN ((w_pf_mn PF_X + w_sn_mn SN_X + w_load_mn_X L) / 2 − θ_MN))

    and the rhythm generator as a current, i_X += w_load_rg_X L (e.g. a negative ``rg_f`` holds the flexor half-centre
    off while the leg is loaded: "no swing before unloading", the load rule of insect and cat stepping). L reaches
    the CPG after the network's ``load_delay`` (afferent conduction + spinal synapses): a delay line sampled at
    every substep start (the force of the ROS2 stage evaluated at that state) and read, by linear interpolation, at
    each stage's own delayed time, so that the delay does not depend on the step (read half a step late instead, the
    sensed load would lag by an amount that shrinks with the step: a first-order error).
    """

    foot: Literal["", "R", "L"] = ""  # "" = no load sensor
    mn_f: float = 0.0  # 1, w_load_mn of MN_F (per body weight)
    mn_e: float = 0.0  # 1, w_load_mn of MN_E (positive: load drives the extensors, stance support)
    rg_f: float = 0.0  # current units per body weight, into RG_F
    rg_e: float = 0.0  # current units per body weight, into RG_E

    def __post_init__(self) -> None:
        if self.foot == "" and any((self.mn_f, self.mn_e, self.rg_f, self.rg_e)):
            raise ConfigError('load: weights given but no foot: set foot = "R" or "L"')


@dataclass(frozen=True)
class Synapse:
    """A coupling synapse between rhythm-generator neurons of two CPGs: the target half-centre receives the current
    ``weight · σ(V_source / slope_k)`` (the form of the author's reciprocal inhibition, cpg_model.md; negative weight
    = inhibitory). Neurons are named ``"<cpg name>.F"`` or ``"<cpg name>.E"``."""

    source: str
    target: str
    weight: float  # current units (negative = inhibitory)
    slope_k: float = 1.0  # V units, > 0

    def __post_init__(self) -> None:
        for name in ("source", "target"):
            v = getattr(self, name)
            if not (isinstance(v, str) and v.count(".") == 1 and v.rsplit(".", 1)[1] in ("F", "E") and v[:-2]):
                raise ConfigError(f'synapse.{name}: expected "<cpg name>.F" or "<cpg name>.E", got {v!r}')
        if self.source == self.target:
            raise ConfigError(f"synapse: a neuron cannot synapse onto itself ({self.source!r})")
        if not (math.isfinite(self.slope_k) and self.slope_k > 0.0):
            raise ConfigError(f"synapse.slope_k: expected a positive number (V units), got {self.slope_k!r}")

    def ends(self) -> tuple[tuple[str, int], tuple[str, int]]:
        """((source CPG, side), (target CPG, side)), side 0 = F, 1 = E."""
        s, t = self.source.rsplit(".", 1), self.target.rsplit(".", 1)
        return (s[0], "FE".index(s[1])), (t[0], "FE".index(t[1]))


@dataclass(frozen=True)
class CPGCoupling:
    """One joint CPG: where it reads and what it drives."""

    name: str
    joint: str  # generalised coordinate read by the sensory neurons, e.g. "R_hip"
    flexors: tuple[str, ...]  # muscles excited by MN_F
    extensors: tuple[str, ...]  # muscles excited by MN_E
    params: CPGParams = field(default_factory=CPGParams)
    flexor: SideParams = field(default_factory=SideParams)
    extensor: SideParams = field(default_factory=SideParams)
    load: LoadSensor = field(default_factory=LoadSensor)

    def __post_init__(self) -> None:
        layout.dof_index(self.joint)
        if self.joint in layout.DOF_NAMES[:3]:
            raise ConfigError(
                f"cpg {self.name}: joint must be a joint DOF {list(layout.JOINT_NAMES)}, got {self.joint!r}"
            )
        for side in ("flexors", "extensors"):
            for m in getattr(self, side):
                try:
                    layout.muscle_index(m)
                except ValueError as exc:
                    raise ConfigError(f"cpg {self.name}.{side}: {exc}") from None

    def side_params(self) -> tuple[CPGParams, CPGParams]:
        """The CPG parameters as seen by the flexor and the extensor motoneuron/sensory neuron."""
        out = []
        for side, s in (("F", self.flexor), ("E", self.extensor)):
            changes = {k: v for k, v in dataclasses.asdict(s).items() if v is not None and not k.startswith("sn_")}
            if s.sn_alpha is not None:
                changes[f"sn_alpha_{side}"] = s.sn_alpha
            if s.sn_theta is not None:
                changes[f"sn_theta_{side}"] = s.sn_theta
            out.append(self.params.replace(**changes))
        return out[0], out[1]


@dataclass(frozen=True)
class LoopConfig:
    """A closed loop: the body option, the integrator substep and the CPG table."""

    description: str
    fixed_trunk: tuple[float, float, float] | None  # (m, m, rad), None = free body
    substep: float  # s, ROS2 step of the combined neural + body state
    initial_joint_angles: tuple[float, float, float, float, float, float]  # rad, R hip knee ankle, L hip knee ankle
    cpgs: tuple[CPGCoupling, ...]
    synapses: tuple[Synapse, ...] = ()  # coupling synapses between the CPGs' rhythm generators
    # s, the foot-load sensors' delay (afferent + spinal), from one substep to HIST_LEN - 2 substeps (fractions of a
    # substep are interpolated): a fixed delay keeps the sensed load independent of the step
    load_delay: float = 0.005
    # free body only: the trunk's start (hip x m, hip y m, trunk angle rad; None = upright, hip at 0.9538 m) and the
    # nine generalised speeds at the start (m/s, rad/s; None = at rest)
    initial_trunk: tuple[float, float, float] | None = None
    initial_speeds: tuple[float, float, float, float, float, float, float, float, float] | None = None
    ground_contact: bool = True  # False: no ground (the seed paper's held-trunk swing "will not interact with ground")
    # True: the muscles' fibre compressive element (nms_gym/body/gait2de.toml [muscle] fiber_compression), which keeps
    # an excited CE against a slack tendon above zero length; False (default) = gait2de as published
    fiber_compression: bool = False
    pd_calibration: str = ""  # PD impairment magnitudes calibrated on this network (nms_gym/impairments/calibrations)
    # The equilibrium aid on a free trunk (nms_gym.body.aid): a file's [aid] table overrides fields of the packaged
    # nms_gym/body/aid.toml (e.g. aid = 0.5); None (no table) = no aid
    aid: AidParams | None = None

    def __post_init__(self) -> None:
        if self.aid is not None:
            if not isinstance(self.aid, AidParams):
                raise ConfigError(f"LoopConfig.aid: expected AidParams or None, got {type(self.aid).__name__}")
            if self.fixed_trunk is not None:
                raise ConfigError("LoopConfig.aid: the equilibrium aid acts on a free trunk; this network holds the "
                                  "trunk (fixed_trunk): remove one of the two")  # fmt: skip
        if self.fixed_trunk is not None and self.initial_trunk is not None:
            raise ConfigError("LoopConfig.initial_trunk: a held trunk starts at fixed_trunk; remove initial_trunk")
        if self.fixed_trunk is not None and self.initial_speeds is not None and any(self.initial_speeds[:3]):
            raise ConfigError("LoopConfig.initial_speeds: a held trunk's speeds (the first three) must be 0")
        if not (math.isfinite(self.load_delay) and self.load_delay > 0.0):
            raise ConfigError(f"LoopConfig.load_delay: expected a positive delay (s), got {self.load_delay!r}")
        if not (1e-5 <= self.substep <= 0.005):
            raise ConfigError(f"LoopConfig.substep: expected 1e-5 <= substep <= 0.005 s, got {self.substep!r}")
        if not self.cpgs:
            raise ConfigError("LoopConfig.cpgs: at least one CPG is needed")
        names = [c.name for c in self.cpgs]
        if len(set(names)) != len(names):
            raise ConfigError(f"LoopConfig.cpgs: duplicate CPG names {names}")
        driven: dict[str, str] = {}
        for c in self.cpgs:
            for side, muscles in (("flexors", c.flexors), ("extensors", c.extensors)):
                for m in muscles:
                    if m in driven:
                        raise ConfigError(f"cpg {c.name}.{side}: muscle {m} is already driven by {driven[m]} "
                                          "(one motoneuron per muscle)")  # fmt: skip
                    driven[m] = f"{c.name}.{side}"
        for i, syn in enumerate(self.synapses):
            for (cpg, _), end in zip(syn.ends(), ("source", "target"), strict=True):
                if cpg not in names:
                    raise ConfigError(f"LoopConfig.synapses[{i}].{end}: unknown CPG {cpg!r}; the CPGs are {names}")
        pairs = [(s.source, s.target) for s in self.synapses]
        twice = sorted({p for p in pairs if pairs.count(p) > 1})
        if twice:
            raise ConfigError(f"LoopConfig.synapses: {twice[0][0]} -> {twice[0][1]} is listed twice (give one weight)")
        if any(c.load.foot for c in self.cpgs) and not (
            self.substep * (1.0 - 1e-9) <= self.load_delay <= (HIST_LEN - 2) * self.substep
        ):
            top = (HIST_LEN - 2) * self.substep
            raise ConfigError(f"LoopConfig.load_delay: expected one substep ({self.substep:g} s) to {HIST_LEN - 2} "
                              f"substeps ({top:g} s, the delay line), got {self.load_delay!r}")  # fmt: skip

    @classmethod
    def from_toml(cls, path: str | Path) -> LoopConfig:
        """Load a loop file (strict: unknown keys are errors)."""
        raw = read_toml(path)
        if "fixed_trunk" in raw and raw["fixed_trunk"] == []:
            raw["fixed_trunk"] = None
        aid = raw.pop("aid", None)
        cfg = from_mapping(cls, raw, where=Path(path).name)
        if aid is None:
            return cfg
        if not isinstance(aid, dict):
            raise ConfigError(f"{Path(path).name}: aid: expected a table of AidParams fields (e.g. [aid] aid = 0.5), "
                              f"got {aid!r}")  # fmt: skip
        try:
            params = AidParams.default().replace(**aid)
        except (ConfigError, TypeError, ValueError) as exc:
            raise ConfigError(f"{Path(path).name}: aid: {exc}") from None
        return dataclasses.replace(cfg, aid=params)

    @classmethod
    def packaged(cls, name: str) -> LoopConfig:
        """A network file of the package, ``nms_gym/loop/<name>.toml`` (e.g. ``"hip_swing"``)."""
        if name not in PACKAGED_NETWORKS:
            raise ConfigError(f"network: unknown packaged network {name!r}; valid are {list(PACKAGED_NETWORKS)}")
        return _packaged(name)

    @classmethod
    def named(cls, network: str) -> LoopConfig:
        """A packaged network by name (:meth:`packaged`), or a network file by path (one with a ``/`` or ending in
        ``.toml``; :meth:`from_toml`)."""
        if not isinstance(network, str) or not network.strip():
            raise ValueError(f"network: expected a packaged network name {list(PACKAGED_NETWORKS)} or the path of a "
                             f"network file, got {network!r}")  # fmt: skip
        if "/" in network or network.endswith(".toml"):
            return cls.from_toml(network)
        return cls.packaged(network)

    @classmethod
    def hip_swing(cls) -> LoopConfig:
        """The seed paper's set-up (``nms_gym/loop/hip_swing.toml``)."""
        return _packaged("hip_swing")


PACKAGED_NETWORKS = tuple(
    sorted(p.name.removesuffix(".toml") for p in resources.files("nms_gym.loop").iterdir() if p.name.endswith(".toml"))
)
"""The network files shipped in ``nms_gym/loop``."""


@functools.cache
def _packaged(name: str) -> LoopConfig:
    with resources.as_file(resources.files("nms_gym.loop") / f"{name}.toml") as path:
        return LoopConfig.from_toml(path)
