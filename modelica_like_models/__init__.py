"""Flexible-joint plants from Modelica-like lumped components, and the reference robot."""
