"""Simulation: the coupled plant compiled to native code (the mission simulation builds on this)."""
