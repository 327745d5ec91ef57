"""The learning core: the switching latent skill model, its trainer, control algebra, metrics."""
