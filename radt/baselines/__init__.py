"""The paper's baselines (section 4, appendix C): offline goal-conditioned methods that read the avoid
regions from an augmented state and are retrained per setting.

    task.py    the baselines' view of a task: augmented state, 0/1 cost, data with regions per episode
    nets.py    3 x 256 MLP actor and critic, input normalisers, Polyak targets
    common.py  config sections, checkpoint file, GoalPolicy (radt.evaluate's PolicyLike) and the one
               checkpoint -> policy path (load_policy: an algorithm's own `Policy` class where it has one),
               run folders
    wgcsl.py   WGCSL (Yang et al. 2022)
    amlag.py   AM-Lag (Actionable Models + a Lagrangian cost constraint, Cao et al. 2024)
    rbsl.py    RbSL (Cao et al. 2024): WGCSL + a Q term as the goal agent, AM-Lag with a fixed multiplier
               on the episodes with cost as the recovery agent, and the cost critic's switch between them

`radt-lab baseline train wgcsl --env maze` trains one into an ordinary run folder.
"""

ALGOS = ("wgcsl", "amlag", "rbsl")
NAMES = {"wgcsl": "WGCSL", "amlag": "AM-Lag", "rbsl": "RbSL"}  # as the paper writes them


def envs() -> tuple[str, ...]:
    """The envs the baselines run on: those whose registry entry gives Cao et al.'s augmented state
    (`baseline_regions`, radt.envs)."""
    from radt.envs import entry, names

    return tuple(n for n in names() if entry(n).baseline_regions)
