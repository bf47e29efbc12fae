"""Gait analysis: rollouts -> gait events, GRF and contact maps, strain, ZMP, energy, report."""
