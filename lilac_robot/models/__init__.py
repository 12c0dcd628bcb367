"""Models: LILAC, LILA, no-language latent actions, imitation; training."""
