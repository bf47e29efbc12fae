"""Checks of the model stack: flex approximation against native flex, MJX against MuJoCo C."""
