"""servo-fmu: FMI co-simulation of three precision servo control papers."""

#: the package's version, in this one place: pyproject.toml reads it, `cosim --version` shows it
__version__ = "0.1.0"
