"""Hand-written C shipped with etcgen as package data (see README.md here)."""
