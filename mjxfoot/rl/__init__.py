"""Learners in JAX (flax, optax): PPO for now; SAC and the DynSyn actor follow."""
