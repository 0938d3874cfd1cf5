"""Identification strategies, one module per method (installed as ``vehid.strategies``)."""
