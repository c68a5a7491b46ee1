"""uuvgrukf: multi-UUV leader-follower formation under acoustic packet loss (GRU-KF reproduction)."""

__version__ = "0.1.0"
