"""IRC5-style cascade P/PI motor-axis controller (seed 001, section 2.2): the C
model ``model.c`` packaged as the ``CascadePPI`` FMU by ``fmus.build``."""
