"""Keyboard teleoperation of a Khepera II: keys, key map, terminal, the app
loop and its safety layers. It imports nothing of the application
(``khepera.app``): the HUD and the autopilot are given to it."""
