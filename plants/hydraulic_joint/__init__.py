"""One valve-controlled hydraulic joint (seed 000, section III-A): the C model
``model.c`` packaged as the ``HydraulicJoint`` FMU, and its parameter presets."""
