"""telecosim: FMU-based co-simulation and transparency optimisation of time-delayed
bilateral teleoperation with the generalized scattering transformation."""

__version__ = "0.1.0"
