"""Li–Openshaw generalization that never makes contours cross (SPEC §12, §17)."""
