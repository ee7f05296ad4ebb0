"""Training the HUMOS c-VAE: losses (HUMOS eq. 1-9), sampling, checkpoints, DDP, the loop."""
