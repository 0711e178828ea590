"""Vision: render, calibrate, track, smooth, synchronise, overlay and validate overhead video."""
