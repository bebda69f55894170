"""Identify the rig from its logs (issue 17): the PAM force map (eq. 10) and the drum (eq. 8).

- :func:`excitation_log`: a log of the open-loop rig under a torque chirp and pressure steps,
  with seeded sensor noise (:mod:`sgo_drake.identification.excitation`);
- :func:`identify`, :func:`identify_pam`, :func:`identify_drum`: least-squares fits with
  standard errors, 95 % intervals, correlations and a conditioning check
  (:mod:`sgo_drake.identification.core`);
- ``sgo-drake identify`` (:mod:`sgo_drake.identification.command`).
"""

from sgo_drake.identification.core import (DRUM_PARAMETERS, PAM_PARAMETERS, FitResult,
                                           IdentificationError, identify, identify_drum,
                                           identify_pam, read_log)
from sgo_drake.identification.excitation import ExcitationLog, excitation_log

__all__ = ["DRUM_PARAMETERS", "PAM_PARAMETERS", "ExcitationLog", "FitResult",
           "IdentificationError", "excitation_log", "identify", "identify_drum",
           "identify_pam", "read_log"]
