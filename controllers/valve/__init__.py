"""Hydraulic joint valve controller (seed 000, section III-B, eq. (1)): the C
model ``model.c`` packaged as the ``ValveController`` FMU by ``fmus.build``."""
