"""wingopt: surrogate-driven, conformally certified glider-wing design study."""

__version__ = "0.1.0"
