"""Upwind finite differences for the spatial gradient (see ``upwind``)."""

from reach.finite_differences.upwind import SCHEMES, Scheme

__all__ = ["SCHEMES", "Scheme"]
