"""The walking-imitation task: pure, vmappable reset/step on MJX for the rigid and flex models."""
