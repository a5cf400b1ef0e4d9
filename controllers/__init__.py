"""Driver and gear-shift controllers (no MuJoCo imports)."""
