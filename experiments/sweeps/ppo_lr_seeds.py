"""8 seeds x 4 learning rates of PPO on the rigid model: 32 runs in one compiled function.

    mjxfoot sweep experiments/sweeps/ppo_lr_seeds.py            # -> runs/sweeps/ppo_lr_seeds
"""

from mjxfoot.rl.sweep import SweepSpec

SWEEP = SweepSpec(
    name="ppo_lr_seeds",
    learner="ppo",
    variant="rigid",
    preset="paper",
    # 32 members share the GPU: 512 worlds each is 16,384 worlds in all
    overrides=("ppo.worlds=512", "total_steps=20000000"),
    seeds=tuple(range(8)),
    grid={"learning_rate": (1e-4, 3e-4, 1e-3, 3e-3)},
)
