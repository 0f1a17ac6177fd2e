"""RADT: the Reach-Avoid Decision Transformer."""
