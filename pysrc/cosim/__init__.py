"""servo-fmu: FMI co-simulation of three precision servo control papers."""

__version__ = "0.1.0"
