"""The package's named things, importable without pydrake: the scenarios by name, the
controllers the command line offers, the backends.

``sgo-drake --help`` builds its parser from these tables alone, so the command line starts
without importing Drake; :mod:`sgo_drake.scenarios` re-exports the scenario table.
"""

from __future__ import annotations

from dataclasses import dataclass

#: The closed-loop controllers the command line offers (each is in both the descent and
#: the landing registry of :mod:`sgo_drake.diagrams.controllers` / ``landing``; a test
#: checks this list against them).
CONTROLLER_NAMES = ("ffpid", "ofmpc", "pdtrc")

#: How a closed loop runs: ``compiled`` (its continuous laws fused into C++
#: SymbolicVectorSystems, :mod:`sgo_drake.diagrams.compiled`) or ``python`` (as built).
BACKENDS = ("compiled", "python")


def check_backend(backend) -> str:
    """``backend`` if it is one of :data:`BACKENDS`, else ValueError naming the allowed."""
    if backend not in BACKENDS:
        raise ValueError(f"backend = {backend!r} is invalid: allowed values are "
                         f"{', '.join(BACKENDS)}")
    return backend


@dataclass(frozen=True)
class ScenarioSpec:
    """A named run: which phase it exercises and its defaults."""

    phase: str  # "descent", "landing" or "mission"
    target: str
    t_final: float
    description: str
    disturbance: str = "none"
    h: float = 1.0
    overrides: tuple = ()  # KEY=VALUE assignments that make the scenario what it is


SCENARIOS = {
    "descent-moon": ScenarioSpec(
        "descent", "moon", 1.1,
        "lunar descent from rest at h = 1 m (paper Section 4.1, Figs. 3, 4, 6); touchdown "
        "would be at 1.107 s"),
    "descent-mars": ScenarioSpec(
        "descent", "mars", 0.73,
        "Martian descent from rest at h = 1 m (paper Section 4.1, Figs. 3, 5, 7); touchdown "
        "would be at 0.733 s"),
    "landing-moon": ScenarioSpec(
        "landing", "moon", 1.0,
        "lunar landing buffering from touchdown at sqrt(2 a_r h) = 1.807 m/s (paper Section "
        "4.2, Fig. 8); full plant"),
    "landing-mars": ScenarioSpec(
        "landing", "mars", 1.0,
        "Martian landing buffering from touchdown at 2.729 m/s (paper Section 4.2, Fig. 9); "
        "full plant"),
    "mission-moon": ScenarioSpec(
        "mission", "moon", 2.2,
        "lunar drop from rest at h = 1 m: descent, touchdown found by a witness at 1.107 s, "
        "landing; full plant"),
    "mission-mars": ScenarioSpec(
        "mission", "mars", 1.8,
        "Martian drop from rest at h = 1 m: descent, touchdown at 0.733 s, landing; full plant"),
}

#: The physical experiment's non-idealities, assumed for the buffer test (paper Section 5A):
#: a 30 ms valve lag, 5 kHz control, speed noise 1e-4 rad/s, load-cell noise 0.5 N.
EXPERIMENT_NON_IDEALITIES = (
    "pam.pressure_time_constant=0.03", "sensors.sample_period=2.0e-4",
    "sensors.omega_noise_std=1.0e-4", "sensors.force_noise_std=0.5",
    "sensors.acceleration_source=filtered")

SCENARIOS.update({
    "buffer-test-moon": ScenarioSpec(
        "landing", "moon", 1.0,
        "paper Section 5A tray test (Fig. 11a): 45 kg tray, F_s = 367.5 N, impact from "
        "h = 1 m, with assumed experiment non-idealities (30 ms valve lag, 5 kHz control, "
        "sensor noise)", overrides=EXPERIMENT_NON_IDEALITIES),
    "buffer-test-mars": ScenarioSpec(
        "landing", "mars", 1.0,
        "paper Section 5A tray test (Fig. 11b): 45 kg tray, F_s = 273.42 N, impact from "
        "h = 1 m, with the same assumed non-idealities", overrides=EXPERIMENT_NON_IDEALITIES),
    "rejection-moon": ScenarioSpec(
        "landing", "moon", 3.0,
        "paper Section 5B (Fig. 12): constant-force hold of the load resting on the support "
        "at its static sag under a seeded irregular force on the load, 20 N peak",
        disturbance="irregular", h=0.0, overrides=("scenario.start=rest",)),
})

#: Default plant of each phase: the paper's descent runs use eq. 7, landing needs the rig.
DEFAULT_PLANT = {"descent": "reduced", "landing": "full", "mission": "full"}


