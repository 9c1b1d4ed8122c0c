"""Flexible-joint plant models from lumped components named after the Modelica Standard Library, the reference robot and its flexible-joint dynamics."""
