"""A sweep that finishes on a laptop CPU: 2 seeds x 2 entropy bonuses, two network sizes.

    mjxfoot sweep experiments/sweeps/tiny_cpu.py
"""

from mjxfoot.rl.sweep import SweepSpec

SWEEP = SweepSpec(
    name="tiny_cpu",
    learner="ppo",
    variant="rigid",
    preset="tiny",
    overrides=("ppo.worlds=4", "ppo.unroll=4", "ppo.epochs=1", "ppo.minibatches=2",
               "total_steps=48", "eval_worlds=0"),
    seeds=(0, 1),
    grid={"entropy_coef": (0.0, 0.01)},
    groups=((), ("ppo.actor_hidden=16",)),
)
