"""Identify the rig from its logs (issue 17): the PAM force map (eq. 10) and the drum (eq. 8).

- :func:`excitation_log`: a log of the open-loop rig under a torque chirp and pressure steps,
  with seeded sensor noise (:mod:`sgo_drake.identification.excitation`);
- :func:`identify`, :func:`identify_pam`, :func:`identify_drum`: least-squares fits with
  standard errors, 95 % intervals, correlations and a conditioning check
  (:mod:`sgo_drake.identification.core`);
- ``sgo-drake identify`` (:mod:`sgo_drake.identification.command`).
"""

from sgo_drake.lazy import lazy_names

_CORE = ["DRUM_PARAMETERS", "PAM_PARAMETERS", "FitResult", "IdentificationError", "identify",
         "identify_drum", "identify_pam", "read_log"]
_EXCITATION = ["ExcitationLog", "excitation_log"]
__all__ = sorted(_CORE + _EXCITATION)

# from their modules on first use (``sgo_drake.lazy``)
__getattr__, __dir__ = lazy_names(__name__, {
    **dict.fromkeys(_CORE, f"{__name__}.core"),
    **dict.fromkeys(_EXCITATION, f"{__name__}.excitation")})
