"""The W modality: from RSS to radii, error bounds, noise flags and ring images (paper §3)."""
