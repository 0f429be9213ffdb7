"""Neural network modules only (no training, no schedulers): the pose denoiser and its
embeddings. See ``docs/generative.md``."""
