"""Controllers: latent actions (LILAC, LILA, no-language), end-effector modes, imitation."""
