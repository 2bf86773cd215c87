"""Cost/accuracy measurement of the HydraulicJoint integrators (not run by the tests)."""
