"""The 37-joint hydraulic humanoid of seed 000: joint table (:mod:`.robot`,
derived in :mod:`.sizing`) and the seeded choreography (:mod:`.choreography`)."""
