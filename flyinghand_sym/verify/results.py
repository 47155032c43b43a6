"""Typed verification results: one dataclass per loop analysis and per subsystem's verdict.

Each result reads like the mapping it serialises to (``result["poles"]``, ``result.items()``), so the
report, the tuning notebooks and ``verify --json`` see the same keys as they always have; ``as_dict``
gives that mapping (the JSON keys documented in README), the attributes give the typed values.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ..control.impedance import DesignedGains


class _Mapping(Mapping):
    """Read access by the JSON keys (``as_dict``) for a result dataclass."""

    def as_dict(self) -> dict:  # pragma: no cover - every result overrides it
        raise NotImplementedError

    def __getitem__(self, key):
        return self.as_dict()[key]

    def __iter__(self):
        return iter(self.as_dict())

    def __len__(self) -> int:
        return len(self.as_dict())


@dataclass(frozen=True, eq=False)
class DiscreteLoop(_Mapping):
    """The loop sampled at its implementation rate: zero-order hold and one sample of delay.

    Attributes
    ----------
    sample_time_s : float
        T (s), 1 / the controller's rate.
    loop_rate_hz : float
        The controller's rate (Hz).
    poles : numpy.ndarray
        Eigenvalues of the sampled loop (z-plane, -).
    spectral_radius : float
        max |z| (-): the sampled loop is stable below 1.
    max_stable_sample_time_s : float
        The largest T with a spectral radius below 1 (s).
    sweep : dict or None
        ``sample_time_s`` and ``spectral_radius`` over a log-spaced range of T, when computed.
    rate_filter : float or None
        The firmware's rate filter when the law is sampled as the firmware runs it (its readings a sample
        late, the rate from two readings through the filter: ``control.linear.sampled_loop``), else None
        (the exact rate, a sample late).
    margins : dict or None
        Gain, phase and delay margins of one axis, continuous and sampled (``verify.loop.stability_margins``).
    port : dict or None
        The sampled port's passivity (``verify.loop.port_passivity``), None when the sampled loop is unstable.
    """

    sample_time_s: float
    loop_rate_hz: float
    poles: np.ndarray
    spectral_radius: float
    max_stable_sample_time_s: float
    sweep: dict | None = None
    delay_samples: int = 1
    hold: str = "zero-order"
    rate_filter: float | None = None
    margins: dict | None = None
    port: dict | None = None

    @property
    def sample_time_margin(self) -> float:
        """max_stable_sample_time_s / sample_time_s (-)."""
        return self.max_stable_sample_time_s / self.sample_time_s

    def as_dict(self) -> dict:
        out = {"sample_time_s": self.sample_time_s, "loop_rate_hz": self.loop_rate_hz,
               "delay_samples": self.delay_samples, "hold": self.hold, "poles": self.poles,
               "spectral_radius": self.spectral_radius, "max_stable_sample_time_s": self.max_stable_sample_time_s,
               "sample_time_margin": self.sample_time_margin, "rate_filter": self.rate_filter,
               "margins": self.margins, "port": self.port}
        if self.sweep is not None:
            out["sweep"] = self.sweep
        return out


@dataclass(frozen=True, eq=False)
class LoopAnalysis(_Mapping):
    """What every impedance loop (13) gets: its storage proof, passivity indices, poles and sampled loop.

    Attributes
    ----------
    storage_function : str
        V = T + P in LaTeX.
    storage_identity_proven : bool
        SymPy reduced dV/dt - (p'^T d - p'^T D p') to 0.
    ofp_index, ifp_index : float or None
        Output / input feedforward passivity indices (python-control + cvxopt), None when the LMI failed.
    ofp_expected : float
        min D (N*s/m): the OFP index the loop has by construction.
    ofp_required : float
        The OFP index the loop must have (N*s/m): ``requirements.min_ofp_share`` of min D.
    passive : bool
        The loop is passive.
    zero_state_observable : bool
        The output p' observes the state (Lemma 6.7's condition).
    poles : numpy.ndarray
        Continuous poles (rad/s).
    natural_frequency, damping_ratio : float
        Of the slowest pole pair (rad/s, -).
    bandwidth_rad_s : float
        -3 dB bandwidth of the set-point response (rad/s).
    discrete : DiscreteLoop
        The sampled loop.
    reasons : list of str
        The failing criteria (empty: the loop passes).
    """

    storage_function: str
    storage_identity_proven: bool
    ofp_index: float | None
    ofp_expected: float
    ofp_required: float
    ofp_note: str
    ifp_index: float | None
    ifp_note: str
    ifp_tolerance: float
    passive: bool
    zero_state_observable: bool
    observability_rank: int
    n_states: int
    poles: np.ndarray
    natural_frequency: float
    damping_ratio: float
    bandwidth_rad_s: float
    discrete: DiscreteLoop
    reasons: list = field(default_factory=list)

    @property
    def ofp_margin(self) -> float | None:
        """The OFP index's margin above the required one (N*s/m), None without an index."""
        return (self.ofp_index - self.ofp_required) if self.ofp_index is not None else None

    def as_dict(self) -> dict:
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out["ofp_margin"] = self.ofp_margin
        out["discrete"] = self.discrete.as_dict()
        return out


@dataclass(frozen=True, eq=False)
class LoopVerdict(_Mapping):
    """One subsystem's impedance loop (13), designed and analysed, with its verdict.

    Attributes
    ----------
    paper : str
        The paper's equations the loop implements.
    closed_loop : str
        The closed loop in words.
    gains : DesignedGains
        Mass (kg), natural frequency (rad/s), damping ratio, K (N/m) and D (N*s/m) of the design.
    loop : LoopAnalysis
        The analysis of the designed loop.
    lemma_6_7 : str
        What Khalil's Lemma 6.7 concludes from the analysis.
    reasons : list of str
        Every failing criterion of the subsystem (empty: it passes).
    requirements : list of Check
        Each requirement of ``[requirements]`` on the loop (``verify.requirements.loop_checks``).
    """

    paper: str
    closed_loop: str
    gains: DesignedGains
    loop: LoopAnalysis
    lemma_6_7: str
    reasons: list
    requirements: list = field(default_factory=list)

    @property
    def verdict(self) -> str:
        """``pass`` without a failing criterion, else ``fail``."""
        return "pass" if not self.reasons else "fail"

    def sections(self) -> dict:
        """The subsystem's own sections, by their JSON keys."""
        own = {f.name for f in dataclasses.fields(LoopVerdict)}
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name not in own}

    def as_dict(self) -> dict:
        g = self.gains
        loop = {k: v for k, v in self.loop.as_dict().items() if k != "reasons"}
        return {"paper": self.paper, "closed_loop": self.closed_loop, "mass_kg": g.mass,
                "natural_frequency_rad_s": g.natural_frequency, "damping_ratio_design": g.damping_ratio,
                "stiffness": g.stiffness, "stiffness_unit": "N/m", "damping": g.damping, "damping_unit": "N*s/m",
                **loop, "lemma_6_7": self.lemma_6_7, **self.sections(),
                "requirements": [c.as_dict() for c in self.requirements], "verdict": self.verdict,
                "reasons": list(self.reasons)}


@dataclass(frozen=True, eq=False)
class UavVerdict(LoopVerdict):
    """The UAV's translational loop, its attitude loop and time-scale separation, hover, the cascade.

    Attributes
    ----------
    attitude : dict
        K_R, K_w, the attitude poles and the separations from the position and manipulator loops.
    hover : dict
        Per hybrid state: the controller's thrust against the weight and the rotors' trim (N).
    cascade : dict
        Per hybrid state: the UAV + manipulator cascade's poles and the coupled nonlinear linearisation.
    """

    attitude: dict = field(default_factory=dict)
    hover: dict = field(default_factory=dict)
    cascade: dict = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class ManipulatorVerdict(LoopVerdict):
    """The delta's loop: the closed loop derived from the model, per state, payload and workspace sweeps.

    Attributes
    ----------
    storage_identity : str
        The identity dV/dt satisfies.
    closed_loop_derived : bool
        The model under the control law reduces to (13).
    states : dict
        Per hybrid state: payload (kg), poles, OFP index and the sampled loop.
    payload_sweep : list of dict
        The loop over payloads up to ``verify.max_payload``.
    workspace_sweep : dict
        The nonlinear loop linearised over the workspace against the design.
    gain_range : dict
        The loop over the gains the firmware accepts (``verify.loop.gain_range``).
    multirate : dict
        The multi-rate law as the flight firmware runs it, against the single-rate one
        (``verify.manipulator.multirate_sweep``).
    """

    storage_identity: str = ""
    closed_loop_derived: bool = False
    states: dict = field(default_factory=dict)
    payload_sweep: list = field(default_factory=list)
    workspace_sweep: dict = field(default_factory=dict)
    gain_range: dict = field(default_factory=dict)
    multirate: dict = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class GripperVerdict(LoopVerdict):
    """The tendon loop, its separation from the manipulator, and the default grasp.

    Attributes
    ----------
    separation : dict
        Gripper over manipulator loop: ratio, requirement, phase lag (deg).
    states : dict
        The loop's summary per hybrid state with its feed-forward tension (N).
    weight_feedforward : dict
        The tension that holds the object's weight in aerial grasp (N).
    grasp : dict
        The default grasp: joint angles (rad), normal forces (N), G's rank and condition, force closure,
        the largest pull it holds (N).
    friction : dict
        The contacts' friction element over sampled states: the least dissipation (W), dissipative.
    gain_range : dict
        The tendon loop over the gains the firmware accepts (``verify.loop.gain_range``).
    """

    separation: dict = field(default_factory=dict)
    states: dict = field(default_factory=dict)
    weight_feedforward: dict = field(default_factory=dict)
    grasp: dict = field(default_factory=dict)
    friction: dict = field(default_factory=dict)
    gain_range: dict = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class AttitudeVerdict(_Mapping):
    """The attitude loop, (13) per body axis about hover, with its verdict.

    Attributes
    ----------
    paper, closed_loop : str
        The paper's reference and the loop in words.
    inertia_kg_m2 : list of 3
        Principal inertias (kg*m^2).
    natural_frequency_rad_s, damping_ratio_design : float
        The design (rad/s, -).
    stiffness, damping : list of 3
        K_R (N*m/rad) and K_w (N*m*s/rad) per axis.
    axes : dict of str to LoopAnalysis
        Roll, pitch, yaw.
    states : dict
        Per hybrid state: the manipulator's static moment (N*m) and what it would do without feed-forward.
    reasons : list of str
        The failing criteria.
    requirements : list of Check
        Each requirement of ``[requirements]`` on the loop (``verify.requirements.loop_checks``).
    """

    paper: str
    closed_loop: str
    inertia_kg_m2: list
    natural_frequency_rad_s: float
    damping_ratio_design: float
    stiffness: list
    damping: list
    storage_identity_proven: bool
    axes: dict
    states: dict
    reasons: list
    requirements: list = field(default_factory=list)

    @property
    def verdict(self) -> str:
        """``pass`` without a failing criterion, else ``fail``."""
        return "pass" if not self.reasons else "fail"

    def as_dict(self) -> dict:
        axes = {k: v.as_dict() for k, v in self.axes.items()}
        a = list(self.axes.values())
        T = a[0].discrete.sample_time_s
        return {"paper": self.paper, "closed_loop": self.closed_loop, "inertia_kg_m2": self.inertia_kg_m2,
                "natural_frequency_rad_s": self.natural_frequency_rad_s,
                "damping_ratio_design": self.damping_ratio_design, "stiffness": self.stiffness,
                "stiffness_unit": "N*m/rad", "damping": self.damping, "damping_unit": "N*m*s/rad",
                "storage_function": a[0].storage_function, "storage_identity_proven": self.storage_identity_proven,
                "axes": axes, "states": self.states,
                "discrete": {"sample_time_s": T, "loop_rate_hz": a[0].discrete.loop_rate_hz,
                             "spectral_radius": max(x.discrete.spectral_radius for x in a),
                             "max_stable_sample_time_s": min(x.discrete.max_stable_sample_time_s for x in a)},
                "requirements": [c.as_dict() for c in self.requirements], "verdict": self.verdict,
                "reasons": list(self.reasons)}


@dataclass(frozen=True, eq=False)
class PreflightVerdict(_Mapping):
    """The checks every command makes before it works (``flyinghand_sym.preflight``), as a verification
    criterion: verify passes only where generate, arduino and simulate (on its mission) accept.

    Attributes
    ----------
    checks : tuple of (str, str or None)
        Each check's name and its refusal (None: passed), in the order the commands make them.
    mission : str
        The mission the simulation's checks were made on.
    fit : dict or None
        The flight firmware's measured fit (``codegen.fit.firmware_fit``: flash, SRAM, the worst tick and their
        budgets) when it was measured.
    """

    checks: tuple
    mission: str
    fit: dict | None = None

    @property
    def reasons(self) -> list:
        """The refusals."""
        return [r for _, r in self.checks if r]

    @property
    def verdict(self) -> str:
        """``pass`` without a refusal, else ``fail``."""
        return "pass" if not self.reasons else "fail"

    def as_dict(self) -> dict:
        return {"checks": [{"check": c, "passed": r is None, "refusal": r} for c, r in self.checks],
                "mission": self.mission, "fit": self.fit, "verdict": self.verdict, "reasons": self.reasons}
