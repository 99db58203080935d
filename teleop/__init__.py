"""Keyboard teleoperation of a Khepera II: keys, key map, live HUD."""
