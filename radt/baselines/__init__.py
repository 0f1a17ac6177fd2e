"""The paper's baselines (section 4, appendix C): offline goal-conditioned methods that read the avoid
regions from an augmented state and are retrained per setting.

    task.py    the baselines' view of a task: augmented state, 0/1 cost, data with regions per episode
    nets.py    3 x 256 MLP actor and critic, input normalisers, Polyak targets
    common.py  config sections, checkpoint file, GoalPolicy (radt.evaluate's PolicyLike), run folders
    wgcsl.py   WGCSL (Yang et al. 2022)
    amlag.py   AM-Lag (Actionable Models + a Lagrangian cost constraint, Cao et al. 2024)

`radt-lab baseline train wgcsl --env maze` trains one into an ordinary run folder.
"""

ALGOS = ("wgcsl", "amlag")  # RbSL (issue #17) is still to come
