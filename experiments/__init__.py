"""Experiment runner, paper reproductions, tables and plots (installed as ``vehid.experiments``)."""
