"""The identifiable parameters' names, models and units (no numpy: the CLI's parser reads
them at start-up)."""

#: Free parameters of each model (those a fit estimates unless fixed).
PAM_PARAMETERS = ("f1", "f2", "k11", "k12", "k21", "k22", "b11", "b12")
DRUM_PARAMETERS = ("J_L", "c_r")
MODELS = ("pam", "drum", "rig")

#: Units of the parameters (report).
UNITS = {"f1": "N", "f2": "N/bar", "k11": "N/m", "k12": "N/(m bar)", "k21": "N/m^2",
         "k22": "N/(m^2 bar)", "b11": "N s/m", "b12": "N s/(m bar)", "J_L": "kg m^2",
         "c_r": "N m s/rad"}
